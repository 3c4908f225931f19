"""The tether-aware guidance planned from the first measured sample (plan_start="first-sample",
docs/approach.md section 15): the plan starts where the robot measures itself, not at the nominal start, and
the flight does not depend on wall time."""
import time

import numpy as np
import pytest

from tsr_plant.navigation import TYPICAL_DEPLOYER_NOISE_STD, TYPICAL_NAV_NOISE_STD, truth_from_plant

from tsr_controller.approach import controller as ctl
from tsr_sil import approaches, core_loop
from tsr_sil.spec import RunSpec

NOISE = {"nav_noise_std": list(TYPICAL_NAV_NOISE_STD), "deployer_noise_std": list(TYPICAL_DEPLOYER_NOISE_STD)}
# a dispersed release, 3 sigma of truth_dispersions.yaml: ejected 0.3 m/s faster, turning at 6 mrad/s
RELEASE = {"initial_deploy_rate_mps": 10.3, "initial_theta_rate_radps": 0.006}
KEPT: list = []  # the controllers the core loop built (for the assertions)


def _keeping_factory(spec, trajectory, **kw):
    c = approaches.APPROACHES[KEPT_NAME[0]](spec, trajectory, **kw)
    KEPT.append(c)
    return c


KEPT_NAME = ["tether-aware"]  # the shipped approach (plans from its first measured sample)


_keeping_factory.uses_plan = False


def _spec(end_s=1.0, seed=4):
    return RunSpec(plant_model="beads", beads=10, approach="keep-first-sample-test", deviation=True,
                   end_time_s=end_s, sensors=NOISE, sensor_seed=seed, plant_params=dict(RELEASE))


@pytest.fixture()
def keeping():
    approaches.register("keep-first-sample-test", _keeping_factory)
    KEPT.clear()
    yield KEPT
    approaches.APPROACHES.pop("keep-first-sample-test")


def test_the_plan_starts_at_the_measured_dispersed_release(keeping):
    spec = _spec()
    result = core_loop.fly(spec.loop_config(), None)
    assert result.status == "ok"
    ctrl = keeping[0].approach
    assert ctrl.cfg.plan_start == "first-sample" and ctrl.plan_fallback is None
    t0, r_meas, v_meas = ctrl.plan_start_state
    assert t0 == 0.0
    plant, _s, _a = core_loop.build_plant(spec.loop_config().plant, 1.0)
    truth = truth_from_plant(plant)[0]  # the release the plant starts from (never given to the controller)
    ref0 = ctrl.reference.at(0.0)
    sigma_r, sigma_v = TYPICAL_NAV_NOISE_STD[0], TYPICAL_NAV_NOISE_STD[2]
    np.testing.assert_allclose(ref0.r, r_meas, atol=1e-6)  # the plan starts at the measured state ...
    np.testing.assert_allclose(ref0.v, v_meas, atol=1e-6)
    assert np.linalg.norm(ref0.r - np.asarray(truth.r_C)) < 5 * sigma_r  # ... which is the truth within noise
    assert np.linalg.norm(ref0.v - np.asarray(truth.v_C)) < 5 * sigma_v
    nominal = ctl.build(ctl.default_config("tether-aware", 230.0))  # the shipped plan: the nominal start
    assert nominal.reference.at(0.0).v[0] == pytest.approx(10.0, abs=0.01)
    assert ref0.v[0] - nominal.reference.at(0.0).v[0] > 0.25  # the 0.3 m/s faster ejection is in the plan
    # the estimator's plan prior reads the same (replanned) guidance the law tracks
    assert keeping[0].estimated.controller is ctrl


def test_the_nominal_start_stays_selectable(keeping):
    KEPT_NAME[0] = "tether-aware-nominal"
    try:
        assert core_loop.fly(_spec(end_s=0.3).loop_config(), None).status == "ok"
    finally:
        KEPT_NAME[0] = "tether-aware"
    ctrl = keeping[0].approach
    assert ctrl.cfg.plan_start == "nominal" and ctrl.plan_start_state is None
    assert ctrl.reference.at(0.0).v[0] == pytest.approx(10.0, abs=0.01)  # not the measured 10.3 m/s


def test_the_first_sample_flight_does_not_depend_on_wall_time(keeping, monkeypatch):
    spec = _spec(end_s=3.0, seed=5)
    a = core_loop.fly(spec.loop_config(), None)
    clock = {"t": 0.0}

    def slow_clock():  # a wall clock that runs 1000 s per call: a badly loaded machine
        clock["t"] += 1000.0
        return clock["t"]
    monkeypatch.setattr(time, "perf_counter", slow_clock)
    monkeypatch.setattr(time, "time", slow_clock)
    monkeypatch.setattr(time, "monotonic", slow_clock)
    b = core_loop.fly(spec.loop_config(), None)
    monkeypatch.undo()
    assert a.status == b.status == "ok"
    assert np.array_equal(a.commanded, b.commanded) and np.array_equal(a.x, b.x)
    ra, rb = keeping[0].approach.reference, keeping[1].approach.reference
    assert np.array_equal(ra.solution["x"], rb.solution["x"])  # the same plan, bit for bit


def test_plan_start_is_validated():
    with pytest.raises(ctl.ApproachConfigError, match="plan_start"):
        ctl.default_config("tether-aware", 230.0, plan_start="truth")
    with pytest.raises(ctl.ApproachConfigError, match="attitude_hold"):
        ctl.default_config("tether-aware", 230.0, attitude_hold="yes")
    with pytest.raises(ctl.ApproachConfigError, match="slack_T_N"):
        ctl.default_config("tether-aware", 230.0, reel=ctl.laws.ReelGains(slack_T_N=-1.0))


def test_the_slack_aware_reel_brake_pays_out_at_the_range_rate_minus_the_take_up():
    from tsr_controller.approach import laws
    from tsr_controller.approach.inputs import ApproachInputs
    ref = laws.Reference(np.array([50.0, 0.0]), np.array([9.5, 0.0]), np.zeros(2), np.array([-0.05, 0.0]), 0.05, -0.03)

    def law(gains):
        return laws.ReelLaw(gains, 2.0, 0.0045, -0.3, 0.1, 0.1)

    def inp(t_p, l0):  # C flies away at 9.5 m/s; the reel pays out at 9.6 m/s
        return ApproachInputs(0.0, (50.0, 0.0), (9.5, 0.0), 0.0, 0.0, l0, 9.6, t_p, (0.0, 0.0))
    slack = laws.ReelGains(slack_T_N=0.025, take_up_mps=0.02, slack_tau_s=1.0)
    on, off = law(slack), law(laws.ReelGains())
    for _ in range(30):  # 3 s of a slack line (zero tension read at the reel)
        a_on, a_off = on.command(inp(0.0, 50.0), ref), off.command(inp(0.0, 50.0), ref)
    assert on.slack and a_on == pytest.approx(-0.03 + (9.5 - 0.02 - 9.6) / 1.0)
    assert not off.slack and a_off != pytest.approx(a_on)
    long_line = law(slack)  # past slack_length_m (a bowed line) the tension law stays in charge
    for _ in range(30):
        a_long = long_line.command(inp(0.0, 400.0), ref)
    assert not long_line.slack and a_long != pytest.approx(a_on)
    taut = law(slack)  # a taut line: the brake stays out
    fresh_off = law(laws.ReelGains())
    assert taut.command(inp(0.05, 50.0), ref) == pytest.approx(fresh_off.command(inp(0.05, 50.0), ref)) and not taut.slack
