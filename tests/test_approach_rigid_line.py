"""The tether-aware reel on a straight rigid line (the design model, `coupled`): compression at C reads as
compression, the straight line's own inertial load, and the capture it gives (docs/approach.md section 14)."""
import math

import numpy as np
import pytest

from tsr_controller.approach import controller as ctl
from tsr_controller.approach import laws
from tsr_controller.approach.estimated import approach_inputs
from tsr_controller.approach.inputs import ApproachInputs
from tsr_plant import model
from tsr_plant.navigation import TYPICAL_DEPLOYER_NOISE_STD, TYPICAL_NAV_NOISE_STD
from tsr_plant.plant_core import Plant, PlantConfig

import tsr_sil
from tsr_sil.spec import RunSpec

NOISE = {"nav_noise_std": list(TYPICAL_NAV_NOISE_STD), "deployer_noise_std": list(TYPICAL_DEPLOYER_NOISE_STD)}


def _inputs(r_C=(600.0, -800.0), v_C=(3.0, -1.0), l0=1000.0, l0_dot=3.0, force=None):
    return ApproachInputs(0.0, r_C, v_C, 0.0, 0.0, l0, l0_dot, 0.05, force)


def test_a_pushing_straight_line_reads_as_compression():
    e = np.array([0.6, -0.8])  # the chord direction P -> C
    push = tuple(0.2 * e)  # the line pushes the robot away from P
    pull = tuple(-0.2 * e)
    assert laws.tension_at_C(push, 1000 * e, 1000.0, "magnitude") == pytest.approx(0.2)  # the law before: taut
    assert laws.tension_at_C(push, 1000 * e, 1000.0, "along_chord") == pytest.approx(-0.2)
    assert laws.tension_at_C(push, 1000 * e, 1000.0, "by_shape") == pytest.approx(-0.2)  # straight: l0 = |PC|
    assert laws.tension_at_C(pull, 1000 * e, 1000.0, "by_shape") == pytest.approx(0.2)
    # a bowed line (paid-out 50 m beyond the chord) whose force at C leaves the chord at 60 degrees: a string
    # carries no shear, its tension is |f|
    bowed = (-0.1 * math.cos(1.0), 0.1 * math.sin(1.0))
    assert laws.tension_at_C(bowed, (1000.0, 0.0), 1050.0, "by_shape") == pytest.approx(0.1)
    assert laws.tension_at_C(bowed, (1000.0, 0.0), 1050.0, "along_chord") == pytest.approx(0.1 * math.cos(1.0))
    assert laws.straightness(1000.5, 1000.0, 1.0) == pytest.approx(0.5)


def test_the_reel_brakes_harder_when_the_straight_line_pushes():
    e = np.array([0.6, -0.8])
    ref = laws.Reference(1000 * e, 3 * e, np.zeros(2), -0.05 * e, 0.05, -0.02)

    def decel(reading):
        law = laws.ReelLaw(laws.ReelGains(tension_C=reading), 2.0, 0.0045, -0.2, 0.1, 0.1)
        return law.command(_inputs(r_C=tuple(1000 * e), v_C=tuple(3 * e), force=tuple(0.2 * e)), ref)
    assert decel("along_chord") < decel("magnitude") - 0.1  # compression: brake; the sign-blind law does not


def test_the_straight_line_inertial_load_is_the_design_models_reel_tension():
    """T_P - T_C of laws.straight_line_inertia_load equals the coupled plant's own tether report."""
    p = model.Params()
    plant = Plant(PlantConfig(variant="coupled", initial_state=(900.0, 4.0, 0.7, 2e-3, 0.6, 0.0), params=p))
    u = np.array([-0.05, 0.1, -0.05, 0.0])
    plant.advance(u)
    rep = plant.tether_state()
    r_c, v_c = model.point_C(plant.x), model.velocity_C(plant.x)
    inp = ApproachInputs(plant.t, tuple(r_c), tuple(v_c), plant.x[4], plant.x[5], plant.x[0], plant.x[1], 0.0)
    load = laws.straight_line_inertia_load(inp, u[0], p.mu, p.omega)
    assert load == pytest.approx(rep["tension_P_N"] - rep["tension_C_N"], rel=1e-9, abs=1e-12)
    assert load > 0.2  # braking 4 kg of line at 0.05 m/s^2


def test_a_negative_pay_out_rate_reading_is_noise_on_a_stopped_reel():
    class Est:
        t_s, r_C, v_C, phi, phi_dot, l0, l0_dot, tension_P = 1.0, (1.0, 0.0), (0.0, 0.0), 0.0, 0.0, 1.0, -0.002, 0.0
        force_C = (0.0, 0.0)
    inp = approach_inputs(Est())
    assert inp.l0_dot == 0.0 and inp.check() == ""


@pytest.mark.parametrize("changes, named", [({"tension_C": "signed"}, "reel.tension_C"),
                                             ({"straight_gate_m": 0.0}, "reel.straight_gate_m")])
def test_reel_reading_configuration_is_validated(changes, named):
    with pytest.raises(ctl.ApproachConfigError, match=named):
        ctl.ApproachConfig(reel=laws.ReelGains(**changes))


@pytest.mark.parametrize("seed", [0, 1])
def test_tether_aware_captures_on_the_coupled_plant(seed):
    """The shipped approach, the estimator in the loop, typical sensor noise, the chapter's deviations,
    t_f = 300 s. With the sign-blind reading C missed by 20 m at t_f: the straight line pushed the robot and the
    reel let it run on. Without the straight-line inertia in the reel set-point (section 15's approach,
    tether-aware-first-sample-slack-hold) seed 0 misses by 0.61 m at t_f (0.62 m over the hold), docs/approach.md
    section 14.1. (At t_f = 230 s it still misses on seed 1 by 1.9 m: the thrust saturates, section 14.)"""
    s = tsr_sil.fly(RunSpec(plant_model="coupled", approach="tether-aware", deviation=True, tf_s=300.0,
                            sensors=NOISE, sensor_seed=seed))
    cap = s["capture"]
    assert s["status"] == "ok" and s["completed"], s.get("reason")
    assert cap["error_C_at_tf_m"] < 0.5 and cap["max_error_C_hold_m"] < 0.5, cap
