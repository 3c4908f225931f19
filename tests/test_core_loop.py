"""The fast core loop (no ROS) against the ROS lockstep SIL, and its pure building blocks."""
import math
import os
import tempfile

import numpy as np
import pytest

# one plan cache per test session (subprocesses inherit it), not the user's ~/.cache
os.environ.setdefault("TSR_PLAN_CACHE", tempfile.mkdtemp(prefix="tsr_plan_cache_"))

from reference_trajectory import simulated_reference
from tsr_sil import core_loop, sil
from tsr_controller.control_law import CONSTANT_GAINS, SCHEDULED_GAINS, TrackingController
from tsr_controller.tracking import Tracker, stamp_time
from tsr_plant import actuators


# ------------------------------------------------------------------ the law and the sampling against numpy oracles
def _law_oracle(law, x, x_ref, u_ref):
    """u = clip(u* - R_d K_PD (x - x*)) written with numpy vectors (control_law's module doc), for comparison."""
    g, p = law.gains, law.params
    e = np.asarray(x, float) - np.asarray(x_ref, float)
    inertia = (p.m_B + p.mu * x[0] / 3) * x[0]
    k_pth, k_dth = (g.k_pth * inertia, g.k_dth * inertia) if law.schedule == "scheduled" else (g.k_pth, g.k_dth)
    v_l, v_th, v_ph = g.k_pl * e[0] + g.k_dl * e[1], k_pth * e[2] + k_dth * e[3], g.k_pph * e[4] + g.k_dph * e[5]
    s, c = math.sin(x[4] - x[2]), math.cos(x[4] - x[2])
    du = -np.array([v_l, s * v_th, -c * v_th, v_ph])
    if law.mode == "coordinated":
        m_star = p.m_B + p.mu * x[0] / 3
        du[3] += (c * -v_th * p.d * (p.m_B / m_star - 1) - p.m_B * p.d * s * -v_l) / p.d_M
    raw = np.asarray(u_ref, float) + du
    return np.clip(raw, law.lower, law.upper), raw, e


@pytest.mark.parametrize("schedule,mode", [("scheduled", "coordinated"), ("scheduled", "traditional"),
                                           ("constant", "coordinated"), ("constant", "traditional")])
def test_the_law_is_the_vector_formula_and_its_array_form_is_its_scalar_form(schedule, mode):
    law = TrackingController(SCHEDULED_GAINS if schedule == "scheduled" else CONSTANT_GAINS, schedule, mode)
    rng = np.random.default_rng(1)
    for _ in range(500):
        x_ref = np.array([rng.uniform(1, 1500), rng.normal(0, 5), rng.normal(0, 0.5), rng.normal(0, 0.01),
                          rng.normal(0, 0.02), rng.normal(0, 0.01)])
        x = x_ref + rng.normal(0, 1, 6) * np.array([1.0, 0.5, 0.05, 0.01, 0.02, 0.02])
        u_ref = rng.uniform(-0.15, 0.15, 4)
        out = law.command(x, x_ref, u_ref)
        u, raw, e = _law_oracle(law, x, x_ref, u_ref)
        np.testing.assert_allclose(out.u_unsaturated, raw, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(out.u, u, rtol=1e-12, atol=1e-15)
        assert np.array_equal(out.error, e) and np.array_equal(out.saturated, out.u != out.u_unsaturated)
        t_u, t_raw, t_sat, t_e = law.command_tuple(tuple(x), tuple(x_ref), tuple(u_ref))
        assert np.array_equal(np.array(t_u), out.u) and np.array_equal(np.array(t_raw), out.u_unsaturated)
        assert np.array_equal(np.array(t_sat), out.saturated) and np.array_equal(np.array(t_e), out.error)


def _sample_oracle(traj, t):
    """Cubic Hermite on (x, xdot) / linear u, held at the ends, written with numpy (views.Sampler's doc)."""
    tt = traj.t
    if t <= tt[0]:
        return traj.x[0], traj.u[0]
    if t >= tt[-1]:
        return traj.x[-1], traj.u[-1]
    k = int(np.searchsorted(tt, t, side="right")) - 1
    h = tt[k + 1] - tt[k]
    s = (t - tt[k]) / h
    u = (1 - s) * traj.u[k] + s * traj.u[k + 1]
    if traj.xdot is None:
        return (1 - s) * traj.x[k] + s * traj.x[k + 1], u
    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
    return h00 * traj.x[k] + h10 * h * traj.xdot[k] + h01 * traj.x[k + 1] + h11 * h * traj.xdot[k + 1], u


def test_trajectory_sampling_is_the_hermite_formula_and_one_implementation():
    traj = simulated_reference(20.0)
    assert traj.sampler is traj.sampler  # built once per trajectory
    rng = np.random.default_rng(2)
    for t in [-1.0, 0.0, 20.0, 25.0, *rng.uniform(0, 20, 500), *np.arange(0, 20, 0.05)]:
        x, u = traj.sample(float(t))
        xo, uo = _sample_oracle(traj, float(t))
        assert np.array_equal(x, xo) and np.array_equal(u, uo)
        assert np.array_equal(np.array(traj.sampler.state(float(t))), x)
    no_rates = type(traj)(traj.t, traj.x, traj.u, None)
    for t in rng.uniform(0, 20, 100):
        assert np.array_equal(no_rates.sample(float(t))[0], _sample_oracle(no_rates, float(t))[0])


def test_tracker_modes_and_safe_commands():
    traj = simulated_reference(10.0)
    law = TrackingController()
    tr = Tracker(law, 0.1, safe_deploy_accel=-0.01)
    d = tr.decide(0.0, traj.x[0])
    assert d.mode == "waiting" and d.u.tolist() == [-0.01, 0, 0, 0]
    tr.set_trajectory(traj)
    d = tr.decide(1.0, traj.x[10])
    assert d.mode == "tracking"
    assert np.array_equal(d.u, law.command(traj.x[10], traj.sample(1.0)[0], traj.sample(1.05)[1]).u)
    d = tr.decide(10.5, traj.x[-1])
    assert d.mode == "holding_final"
    assert np.array_equal(d.u, law.command(traj.x[-1], traj.x[-1], np.zeros(4)).u)
    bad = traj.x[0].copy()
    bad[0] = -1.0
    d = tr.decide(1.0, bad)
    assert d.mode == "invalid_state" and "tether length" in d.problem and d.u.tolist() == [-0.01, 0, 0, 0]
    bad[0] = math.nan
    assert tr.decide(1.0, bad).mode == "invalid_state"
    assert tr.decide_fast(1.0, tuple(bad))[1] == "invalid_state"


def test_stamp_time_is_the_receivers_float():
    from tsr_msgs_py.views import seconds_to_stamp, stamp_to_seconds
    for k in (0, 1, 7, 123, 2299, 2300, 100000):
        t_ns = k * 100_000_000
        assert stamp_time(t_ns) == stamp_to_seconds(seconds_to_stamp(t_ns * 1e-9))


# ------------------------------------------------------------------ actuators
def test_ideal_actuators_pass_the_input_through_unchanged():
    a = actuators.Actuators()
    u = (-0.1, 0.123456789, -0.2, 1e-17)
    assert a.ideal and a.apply(5.0, u) is u and all(a.accept() for _ in range(100))


def test_actuator_errors_and_faults():
    cfg = actuators.ActuatorConfig(thrust_scale=(0.5, 1.0, 2.0), deploy_accel_scale=1.1, deploy_accel_bias_mps2=0.01,
                                   fault_thruster="F_Bz", fault_mode="stuck", fault_value=0.05, fault_start_s=10.0,
                                   fault_end_s=20.0)
    a = actuators.Actuators(cfg)
    assert a.apply(0.0, (-0.1, 0.1, 0.1, 0.1)) == pytest.approx((-0.1 * 1.1 + 0.01, 0.05, 0.1, 0.2))
    assert a.apply(10.0, (-0.1, 0.1, 0.1, 0.1))[2] == 0.05 and a.apply(20.0, (0, 0, 0.1, 0))[2] == 0.1
    dead = actuators.Actuators(actuators.ActuatorConfig(fault_thruster="F_Bx", fault_mode="scale", fault_value=0.0))
    assert dead.apply(3.0, (0.0, 0.2, 0.1, 0.0))[1] == 0.0
    tilt = actuators.Actuators(actuators.ActuatorConfig(misalignment_rad=(0.1, 0.0)))
    fx, fz = tilt.apply(0.0, (0.0, 0.2, 0.0, 0.0))[1:3]
    assert fx == pytest.approx(0.2 * math.cos(0.1)) and fz == pytest.approx(0.2 * math.sin(0.1))


def test_command_drops_are_seeded_and_at_the_requested_rate():
    def draws(seed):
        a = actuators.Actuators(actuators.ActuatorConfig(command_drop_probability=0.2, seed=seed))
        return [a.accept() for _ in range(5000)]
    assert draws(3) == draws(3) and draws(3) != draws(4)
    assert 0.18 < 1 - np.mean(draws(3)) < 0.22


@pytest.mark.parametrize("values,match", [
    ({"actuator_thrust_scale": [1.0, -0.1, 1.0]}, "actuator_thrust_scale"),
    ({"actuator_misalignment_rad": [0.1]}, "2 values"),
    ({"fault_mode": "stuck"}, "fault_thruster"),
    ({"fault_thruster": "F_Q", "fault_mode": "scale"}, "fault_thruster"),
    ({"command_drop_probability": 1.5}, "command_drop_probability"),
    ({"fault_start_s": 5.0, "fault_end_s": 1.0}, "fault window"),
])
def test_bad_actuator_values_are_refused_with_the_reason(values, match):
    with pytest.raises(ValueError, match=match):
        actuators.config_from_values(values)


def test_actuator_parameter_table_is_declarable():
    names = [p.name for p in actuators.PARAMS]
    assert len(names) == len(set(names))
    cfg = actuators.config_from_values({p.name: p.default for p in actuators.PARAMS})
    assert cfg.ideal


# ------------------------------------------------------------------ the core loop equals the ROS lockstep SIL
@pytest.fixture(scope="module")
def saved_plan(tmp_path_factory):
    """The nominal chapter plan (planned once), saved as `tsr-sil --plan` reads it."""
    path = tmp_path_factory.mktemp("plan") / "chapter.npz"
    traj = core_loop.plan(core_loop.PlanSpec())
    traj.save(path)
    return path, traj


@pytest.fixture(scope="module")
def ros_run(saved_plan, tmp_path_factory):
    """One in-process ROS lockstep SIL run from the chapter's deviations on the saved plan, recorded."""
    from tsr_msgs_py import topics
    from tsr_msgs_py.bag import BagReader, decode
    from tsr_msgs_py.views import Command, State

    path, _ = saved_plan
    bag = tmp_path_factory.mktemp("bag") / "sil.mcap"
    argv = ["--scenario", "chapter", "--deviation", "--json", "--plan", str(path), "--bag", str(bag),
            "--bag-topics", topics.STATE, topics.APPLIED_COMMAND]
    args = sil.build_parser().parse_args(argv)
    summary = sil.run(args)
    states, applied = [], []
    for m in BagReader(bag).messages([topics.STATE, topics.APPLIED_COMMAND]):
        msg = decode(m)
        if m.topic == topics.STATE:
            s = State.from_msg(msg)
            states.append((s.t, *s.x))
        else:
            c = Command.from_msg(msg)
            applied.append((c.t, *c.u))
    return args, summary, np.array(sorted(states)), np.array(sorted(applied))


def test_core_loop_gives_the_ros_sil_state_stream_bit_for_bit(ros_run, saved_plan):
    args, summary, states, applied = ros_run
    _, traj = saved_plan
    from tsr_msgs_py.views import Trajectory
    cfg, spec = core_loop.config_from_sil_args(args)
    res = core_loop.fly(cfg, core_loop.wire_trajectory(Trajectory.load(saved_plan[0])))
    assert res.status == "ok" and summary["lockstep_timeouts"] == 0
    assert states.shape == (res.t.size, 7) and applied.shape == (res.applied.shape[0], 5)
    assert np.array_equal(states[:, 0], res.t)
    assert np.array_equal(states[:, 1:], res.x), f"max |diff| {np.max(np.abs(states[:, 1:] - res.x))}"
    assert np.array_equal(applied[:, 1:], res.applied)
    out = core_loop.summarize(res, traj)
    assert out["final_error_C_m"] == summary["final_error_C_m"] and out["fuel"] == summary["fuel"]
    assert out["saturation_percent"] == summary["saturation_percent"]
    assert out["max_error_theta"] == summary["max_error_theta"]
    assert out["min_tether_tension_N"] == summary["min_tether_tension_N"]
    assert out["slack_percent"] == summary["slack_percent"]


def test_a_campaign_with_every_dispersion_fixed_at_nominal_reproduces_tsr_sil_deviation(ros_run, saved_plan):
    from tsr_sil import campaign
    from tsr_msgs_py.views import Trajectory

    args, summary, _states, _applied = ros_run
    nominal = {"l0": 1.0, "l_dot0": 10.0, "theta0": 0.0, "theta_dot0": 0.0, "phi0": 0.0, "phi_dot0": 0.0,
               "m_B": 2.0, "I_B": 0.1, "mu": 0.0045, "d": 0.3, "thrust_scale_F_Bx": 1.0, "thrust_scale_F_Bz": 1.0,
               "thrust_scale_F_M": 1.0, "misalignment_F_Bx": 0.0, "misalignment_F_Bz": 0.0,
               "deploy_accel_scale": 1.0, "deploy_accel_bias": 0.0, "sensor_noise_theta": 0.0,
               "sensor_bias_phi": 0.0, "sensor_latency": 0, "fault_thruster": "none", "command_drop": 0.0}
    c = campaign.parse_campaign({"deviation": True, "runs": 2, "seed": 11,
                                 "dispersions": {k: {"dist": "fixed", "value": v} for k, v in nominal.items()}})
    traj = core_loop.wire_trajectory(Trajectory.load(saved_plan[0]))
    for run_id in (0, 1):
        row = campaign.run_one(c.to_payload(), run_id, traj)
        assert row["status"] == "ok", row["reason"]
        assert row["final_error_C_m"] == summary["final_error_C_m"]
        assert row["final_error_B_m"] == summary["final_error_B_m"]
        f = summary["fuel"]
        assert (row["fuel_F_Bx"], row["fuel_F_Bz"], row["fuel_F_M"], row["fuel_total"], row["J"]) == (
            f["F_Bx"], f["F_Bz"], f["F_M"], f["total"], f["J"])
        assert row["sat_l_ddot0"] == summary["saturation_percent"]["l_ddot0"]
        assert row["max_error_theta"] == summary["max_error_theta"] and row["max_error_l"] == summary["max_error_l"]
        assert row["min_tension_N"] == summary["min_tether_tension_N"]
        assert row["steps"] == summary["steps"]


def test_core_loop_equals_the_ros_sil_with_sensor_errors_actuator_faults_and_drops(saved_plan, tmp_path):
    """The plant node wires sensors, actuators, faults and drops exactly as the core loop: campaigns replay."""
    from tsr_msgs_py import topics
    from tsr_msgs_py.bag import BagReader, decode
    from tsr_msgs_py.views import State, Trajectory

    path, _ = saved_plan
    bag = tmp_path / "dispersed.mcap"
    dispersed = ["sensor_noise_std=[0.01, 0.001, 2e-5, 2e-6, 5e-4, 5e-5]", "sensor_bias=[0.005, 0, 1e-5, 0, 0, 0]",
                 "sensor_latency_periods=1", "sensor_seed=11", "actuator_thrust_scale=[0.97, 1.02, 1.0]",
                 "actuator_misalignment_rad=[0.005, -0.004]", "deploy_accel_scale=1.01",
                 "fault_thruster=F_Bz", "fault_mode=scale", "fault_value=0.5", "fault_start_s=50.0",
                 "fault_end_s=80.0", "command_drop_probability=0.03", "actuator_seed=5",
                 "initial_phi_rate_radps=0.002", "m_B=2.04"]
    argv = ["--deviation", "--json", "--quiet", "--plan", str(path), "--bag", str(bag), "--bag-topics",
            topics.TRUTH_STATE, *[a for item in dispersed for a in ("--plant-param", item)]]
    args = sil.build_parser().parse_args(argv)
    summary = sil.run(args)
    truth = np.array(sorted((s.t, *s.x) for s in (State.from_msg(decode(m))
                                                   for m in BagReader(bag).messages([topics.TRUTH_STATE]))))
    cfg, _ = core_loop.config_from_sil_args(args)
    res = core_loop.fly(cfg, core_loop.wire_trajectory(Trajectory.load(path)))
    assert summary["lockstep_timeouts"] == 0 and res.plant_stats["dropped_commands"] > 0
    assert truth.shape == (res.t.size, 7)
    assert np.array_equal(truth[:, 1:], res.x), f"max |diff| {np.max(np.abs(truth[:, 1:] - res.x))}"


def _integrated():
    """tsr-sil --plant-param and a plant node that declares the sensor and actuator parameters."""
    from tsr_sil import campaign
    from tsr_plant import plant_node
    declared = {p.name for p in plant_node.PARAMS}
    return campaign.sil_has_plant_param() and {"sensor_noise_std", "sensor_seed", "actuator_thrust_scale",
                                                "command_drop_probability", "fault_thruster"} <= declared


def test_core_loop_equals_the_ros_sil_with_sensor_noise_latency_actuator_errors_and_drops(saved_plan, tmp_path):
    from tsr_sil import campaign
    assert _integrated()  # the plant node declares the sensor / actuator table and tsr-sil passes it
    from tsr_msgs_py import topics
    from tsr_msgs_py.bag import BagReader, decode
    from tsr_msgs_py.views import State, Trajectory

    params = {"sensor_noise_std": [0.005, 0.001, 1e-5, 1e-6, 2e-4, 5e-5], "sensor_bias": [0.0, 0.0, 1e-5, 0.0, 1e-4, 0.0],
              "sensor_latency_periods": 1, "sensor_seed": 42, "actuator_thrust_scale": [1.02, 0.97, 1.01],
              "actuator_misalignment_rad": [0.005, -0.004], "deploy_accel_bias_mps2": 0.0005,
              "command_drop_probability": 0.03, "actuator_seed": 7, "fault_thruster": "F_Bz", "fault_mode": "scale",
              "fault_value": 0.5, "fault_start_s": 30.0, "fault_end_s": 40.0, "m_B": 2.05}
    bag = tmp_path / "sil.mcap"
    argv = ["--scenario", "chapter", "--deviation", "--json", "--plan", str(saved_plan[0]), "--bag", str(bag),
            "--bag-topics", topics.STATE]
    for k, v in params.items():
        argv += ["--plant-param", f"{k}={campaign._format_param(v)}"]
    args = sil.build_parser().parse_args(argv)
    sil.run(args)
    measured = sorted((s.t, *s.x) for s in (State.from_msg(decode(m)) for m in BagReader(bag).messages([topics.STATE])))
    cfg, _ = core_loop.config_from_sil_args(args)
    res = core_loop.fly(cfg, core_loop.wire_trajectory(Trajectory.load(saved_plan[0])))
    assert res.status == "ok"
    measured = np.array(measured)
    assert np.array_equal(measured[:, 0], res.t) and np.array_equal(measured[:, 1:], res.y)
