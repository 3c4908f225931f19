"""The approach package (tsr_controller.approach): laws, guidance, controller and one short truth-plant flight."""
import math

import numpy as np
import pytest

from tsr_controller.approach import controller as ctl
from tsr_controller.approach import harness, laws
from tsr_controller.approach.cw import MinEnergyTransfer, cw_drift
from tsr_controller.approach.inputs import ApproachInputs, cartesian_from_polar
from tsr_plant import scenario
from tsr_plant.model import Params

W = Params().omega


def _inputs(**kw):
    base = dict(t=10.0, r_C=(100.0, -20.0), v_C=(8.0, -1.0), phi=0.1, phi_dot=0.0, l0=102.0, l0_dot=8.0,
                tension_P=0.05, line_force_C=(-0.05, 0.01))
    base.update(kw)
    return ApproachInputs(**base)


def test_min_energy_transfer_reaches_the_end_state():
    x0, xf = np.array([1.0, 0.0, 10.0, 0.0]), np.array([1000.0, -1000.0, 0.0, 0.0])
    tr = MinEnergyTransfer(x0, xf, 300.0, W, dt=0.05)
    # integrate the CW dynamics under the tabulated control (RK4 on the grid) and land on x_f
    x, h = x0.copy(), 0.05
    for k in range(6000):
        def f(t, x):
            return np.r_[x[2:], cw_drift(x[:2], x[2:], W) + tr.sample(t)[2]]
        t = k * h
        k1 = f(t, x)
        k2 = f(t + h / 2, x + h / 2 * k1)
        k3 = f(t + h / 2, x + h / 2 * k2)
        k4 = f(t + h, x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert np.linalg.norm(x[:2] - xf[:2]) < 0.05
    assert np.linalg.norm(x[2:]) < 1e-3


def test_reel_law_never_commands_reel_in():
    law = laws.ReelLaw(laws.ReelGains(k_T=5.0, k_v=1.0), 2.0, 0.0045, -0.2, 0.1, 0.1)
    ref = laws.Reference(np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2), 0.5, -0.2)
    rng = np.random.default_rng(1)
    for _ in range(500):
        l0_dot = float(rng.choice([0.0, 1e-4, 0.005, 0.3, 5.0]))
        inp = _inputs(l0_dot=l0_dot, tension_P=float(rng.uniform(0, 0.1)), v_C=tuple(rng.normal(0, 3, 2)))
        a = law.command(inp, ref)
        assert -0.2 <= a <= 0.1
        assert l0_dot + 0.1 * a >= -1e-15  # the rate after one period stays >= 0


@pytest.fixture(scope="module")
def free_flyer():
    return ctl.build(ctl.ApproachConfig(approach="free-flyer", t_f=300.0))


def test_commands_respect_the_plant_limits(free_flyer):
    rng = np.random.default_rng(2)
    for k in range(300):
        inp = _inputs(t=k * 0.1, r_C=tuple(rng.normal(300, 200, 2)), v_C=tuple(rng.normal(0, 20, 2)),
                      phi=float(rng.uniform(-4, 4)), phi_dot=float(rng.normal(0, 2)),
                      line_force_C=tuple(rng.normal(0, 5, 2)))
        u = free_flyer.command(k * 100_000_000, inp)
        assert scenario.PLANT_LIMITS.deploy_accel_min <= u[0] <= scenario.PLANT_LIMITS.deploy_accel_max
        assert np.all(np.abs(u[1:]) <= 0.2 + 1e-12)


def test_saturation_keeps_the_thrust_direction():
    fx, fz, sat = laws.saturate_direction(0.6, -0.3, 0.2)
    assert sat and max(abs(fx), abs(fz)) == pytest.approx(0.2)
    assert math.atan2(fz, fx) == pytest.approx(math.atan2(-0.3, 0.6))


def test_body_axes_round_trip():
    phi = 0.7
    fbx, fbz = laws.body_from_world((0.1, -0.05), phi)
    # R(phi) (F_Bx, F_Bz) of docs/truth_plant.md gives the world force back
    assert fbx * math.cos(phi) + fbz * math.sin(phi) == pytest.approx(0.1)
    assert -fbx * math.sin(phi) + fbz * math.cos(phi) == pytest.approx(-0.05)


def test_attitude_follows_the_line_direction():
    # line pulling C toward -x: x_B along +x, phi = 0; no line force: the chord direction
    assert laws.line_direction_angle(_inputs(line_force_C=(-0.1, 0.0)), 1e-3) == pytest.approx(0.0)
    th = math.atan2(20.0, 100.0)
    assert laws.line_direction_angle(_inputs(line_force_C=None), 1e-3) == pytest.approx(th)


def test_invalid_inputs_give_the_safe_command(free_flyer):
    u = free_flyer.command(0, _inputs(r_C=(math.nan, 0.0)))
    assert free_flyer.mode == "invalid_input" and np.all(u == 0)
    assert "l0_dot" in _inputs(l0_dot=-1.0).check()


@pytest.mark.parametrize("kw, words", [
    ({"approach": "chapter"}, "approach"),
    ({"t_f": -5.0}, "t_f"),
    ({"translation_w_rad_s": math.nan}, "translation_w_rad_s"),
    ({"tension_ref_N": 0.0}, "tension_ref_N"),
    ({"deploy_accel_min": 0.1, "deploy_accel_max": 0.2}, "bracket"),
    ({"reel": laws.ReelGains(k_T=-1.0)}, "reel.k_T"),
])
def test_bad_configuration_is_refused_with_the_reason(kw, words):
    with pytest.raises(ctl.ApproachConfigError, match=words):
        ctl.ApproachConfig(**kw)


def test_harness_cli_bad_input_is_one_line_exit_2(capsys):
    assert harness.main(["--approach", "free-flyer", "--tf", "300", "--beads", "0"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "n_beads" in err
    with pytest.raises(SystemExit) as exc:
        harness.main(["--approach", "nonsense"])
    assert exc.value.code == 2


@pytest.fixture(scope="module")
def tether_aware():
    """The shipped tether-aware controller at t_f = 230 s (one plan for the tests below)."""
    return ctl.build(ctl.default_config("tether-aware", 230.0))


def test_tether_aware_plan_respects_its_constraints(tether_aware):
    s, g = tether_aware.reference.solution, tether_aware.reference.g
    rn = np.linalg.norm(s["x"][:2], axis=0)
    cap = g.tension_floor_N + (g.tension_brake_N - g.tension_floor_N) / (1 + (rn / g.brake_length_m) ** 4)
    assert np.all(s["T"] >= g.tension_floor_N - 1e-6) and np.all(s["T"] <= cap + 1e-6)
    assert np.all(np.linalg.norm(s["F"], axis=0) <= g.thrust_max_N + 1e-6)
    assert np.allclose(s["x"][:, -1], [1000.0, -1000.0, 0.0, 0.0], atol=1e-6)
    r0, _ = cartesian_from_polar(scenario.initial_state())
    assert np.allclose(s["x"][:2, 0], r0)
    assert np.all(np.sum(s["x"][:2] * s["x"][2:], axis=0) >= -1e-6)  # passive reel: range never shrinks
    assert s["T"][:10].max() > 2 * g.tension_floor_N  # the reel brakes while the line is short


def test_short_capture_on_the_truth_plant(tether_aware):
    """Tether-aware at the chapter's t_f = 230 s on beads N = 10 from the chapter's deviations, perfect sensors:
    within 0.5 m at t_f and t_f + 20 s, no snap load above 2 N at C or P, never reeling in."""
    c = ctl.ApproachController(tether_aware.cfg, tether_aware.reference)
    spec = harness.FlightSpec(approach="tether-aware", t_f=230.0, n_beads=10, noise=False)
    out = harness.fly(spec, cfg=c.cfg, controller=c)
    assert out["status"] == "ok"
    assert out["error_tf_m"] <= 0.5 and out["error_tf20_m"] <= 0.5
    assert out["peak_tension_C_N"] <= 2.0 and out["peak_tension_P_N"] <= 2.0
