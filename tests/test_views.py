"""Message views: round trips through the standard messages, and validation errors."""
import math

import numpy as np
import pytest

from tsr_msgs_py.views import Command, State, Trajectory, ValidationError


def test_state_round_trip_and_names():
    x = np.array([12.5, 9.8, 0.1, 1e-3, -0.01, 2e-3])
    msg = State(3.25, x).to_msg()
    assert list(msg.name) == ["tether_length", "tether_angle", "attitude"]
    assert msg.header.stamp.sec == 3 and msg.header.stamp.nanosec == 250_000_000
    back = State.from_msg(msg)
    assert back.t == 3.25
    np.testing.assert_array_equal(back.x, x)


def test_command_round_trip():
    msg = Command(0.1, [-0.2, 0.01, -0.02, 0.003]).to_msg()
    np.testing.assert_array_equal(Command.from_msg(msg).u, [-0.2, 0.01, -0.02, 0.003])


@pytest.mark.parametrize("mutate, match", [
    (lambda m: setattr(m, "effort", [0.0, 0.0, 0.0]), "expected 4 values"),
    (lambda m: setattr(m, "effort", [0.0, math.nan, 0.0, 0.0]), "non-finite"),
    (lambda m: setattr(m, "effort", [0.0, 0.0, math.inf, 0.0]), "non-finite"),
    (lambda m: setattr(m, "name", ["a", "b", "c", "d"]), "names"),
    (lambda m: setattr(m, "name", []), "names"),
])
def test_bad_commands_raise_one_clear_error(mutate, match):
    msg = Command(0.0, [0, 0, 0, 0]).to_msg()
    mutate(msg)
    with pytest.raises(ValidationError, match=match):
        Command.from_msg(msg)


def test_bad_states_raise():
    msg = State(0.0, np.zeros(6)).to_msg()
    msg.velocity = [0.0, 0.0]
    with pytest.raises(ValidationError, match="state velocity: expected 3"):
        State.from_msg(msg)
    with pytest.raises(ValidationError, match="time"):
        State(float("nan"), np.zeros(6))


def make_trajectory(n=20):
    t = np.linspace(0, 10, n)
    x = np.column_stack([1 + t**2, 2 * t, np.sin(t), np.cos(t), 0.01 * t, 0.01 * np.ones(n)])
    xd = np.column_stack([2 * t, 2 * np.ones(n), np.cos(t), -np.sin(t), 0.01 * np.ones(n), np.zeros(n)])
    u = np.column_stack([np.ones(n) * -0.1, 0.1 * np.sin(t), np.zeros(n), np.linspace(-0.1, 0.1, n)])
    return Trajectory(t, x, u, xd, {"model": "coupled", "cost": 1.5}, start_time=2.0)


def test_trajectory_round_trip_sampling_and_file(tmp_path):
    traj = make_trajectory()
    back = Trajectory.from_msg(traj.to_msg())
    np.testing.assert_allclose(back.t, traj.t, atol=1e-9)
    np.testing.assert_allclose(back.x, traj.x)
    np.testing.assert_allclose(back.xdot, traj.xdot)
    assert back.start_time == 2.0
    x, u = traj.sample(5.0)  # Hermite on (value, rate): exact for the quadratic l(t)
    assert x[0] == pytest.approx(26.0, rel=1e-12)
    assert x[2] == pytest.approx(math.sin(5.0), abs=1e-3)
    assert traj.u[:, 3].min() <= u[3] <= traj.u[:, 3].max()
    np.testing.assert_array_equal(traj.sample(-1)[0], traj.x[0])
    np.testing.assert_array_equal(traj.sample(99)[1], traj.u[-1])
    path = tmp_path / "plan.npz"
    traj.save(path)
    loaded = Trajectory.load(path)
    assert loaded.info == {"model": "coupled", "cost": 1.5}
    np.testing.assert_array_equal(loaded.x, traj.x)


def test_trajectory_validation():
    traj = make_trajectory()
    with pytest.raises(ValidationError, match="strictly increasing"):
        Trajectory(traj.t[::-1], traj.x, traj.u)
    with pytest.raises(ValidationError, match="shape"):
        Trajectory(traj.t, traj.x[:, :5], traj.u)
    bad = traj.x.copy()
    bad[3, 2] = np.nan
    with pytest.raises(ValidationError, match="non-finite"):
        Trajectory(traj.t, bad, traj.u)
    msg = traj.to_msg()
    msg.points[4].effort = [0.0]
    with pytest.raises(ValidationError, match="point 4 effort"):
        Trajectory.from_msg(msg)
    with pytest.raises(ValidationError, match="trajectory file .*(cannot read|missing)"):
        Trajectory.load(__file__)


def test_metric_constants_mirror_the_scenario():
    from tsr_msgs_py import metrics
    from tsr_plant import scenario

    assert metrics.CAPTURE_POINT_XZ_M == scenario.CAPTURE_POINT_XZ_M
    np.testing.assert_array_equal(metrics.PLANT_LOWER, scenario.PLANT_LIMITS.lower)
    np.testing.assert_array_equal(metrics.PLANT_UPPER, scenario.PLANT_LIMITS.upper)
    from tsr_msgs_py import report
    from tsr_plant import model

    assert report.DEFAULT_D_M == model.Params().d
