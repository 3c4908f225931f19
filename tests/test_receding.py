"""Receding-horizon tether-aware guidance (approach/receding.py): deterministic replans, failed replans keep
the plan, configuration refused with the reason. Short flights on beads N = 10 (45 s, three replans)."""
import copy
import dataclasses

import numpy as np
import pytest

from tsr_controller.approach import controller as ctl
from tsr_controller.approach import harness, receding
from tsr_controller.approach.inputs import from_measurement, truth_line_force

T_F = 230.0


@pytest.fixture(scope="module")
def receding_controller():
    """One tether-aware controller replanning every 15 s (the first plan made once, copied per flight)."""
    return receding.build(ctl.default_config("tether-aware", T_F), receding.RecedingConfig(replan_period_s=15.0))


def _fly(controller, seconds: float = 46.0):
    """Commands of a short flight on beads N = 10 from the chapter's deviations, sensor noise on."""
    spec = harness.FlightSpec(t_f=T_F, n_beads=10)
    plant, sensor, actuators = harness.build_plant(spec, ctl.Params())
    commands = []
    while plant.t < seconds:
        y = sensor.measure(plant.x)
        l0, l0_dot, t_p = harness.deployer_readings(plant)
        inp = from_measurement(plant.t_ns * 1e-9, y, l0, l0_dot, t_p, truth_line_force(plant))
        u = controller.command(plant.t_ns, inp)
        commands.append(u)
        plant.advance(actuators.apply(plant.t, u))
    return np.array(commands)


def test_replanning_flight_is_deterministic(receding_controller):
    a, b = copy.deepcopy(receding_controller), copy.deepcopy(receding_controller)
    ua, ub = _fly(a), _fly(b)
    assert a.reference.stats["replans"] == 3 and a.reference.stats["failed"] == 0
    assert np.array_equal(ua, ub)  # bit-identical, no wall-clock dependence
    assert np.array_equal(a.reference._x, b.reference._x)
    # the reference was replaced: the last plan starts at the last replan (45 s), at the measured state
    assert a.reference._t[0] == pytest.approx(45.0, abs=0.11)
    assert not np.array_equal(a.reference._x, receding_controller.reference._x)


def test_failed_replan_keeps_the_plan(receding_controller):
    c = copy.deepcopy(receding_controller)
    c.reference.rh = dataclasses.replace(c.reference.rh, max_iter=1)  # no replan can converge in 1 iteration
    before = (c.reference._t.copy(), c.reference._x.copy())
    _fly(c, seconds=16.0)
    st = c.reference.stats
    assert st["replans"] == 1 and st["failed"] == 1 and "failed" in st["failures"][0][1]
    assert np.array_equal(c.reference._t, before[0]) and np.array_equal(c.reference._x, before[1])


@pytest.mark.parametrize("kw, words", [({"replan_period_s": -1.0}, "replan_period_s"),
                                       ({"replan_period_s": 0.01}, "0 (off)"),
                                       ({"behind_thrust_max_N": float("nan")}, "behind_thrust_max_N")])
def test_bad_receding_configuration_is_refused(kw, words):
    with pytest.raises(ctl.ApproachConfigError, match=words.replace("(", r"\(").replace(")", r"\)")):
        receding.RecedingConfig(**kw)


def test_period_zero_is_the_plan_once_approach():
    with pytest.raises(ctl.ApproachConfigError, match="tether-aware"):
        receding.build(ctl.default_config("free-flyer", T_F))
    assert receding.APPROACH == "tether-aware-rh"
