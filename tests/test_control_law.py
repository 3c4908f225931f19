"""The tracking law without ROS: stability of each loop, convergence from the chapter's deviations."""
import math

import numpy as np
import pytest

from reference_trajectory import simulated_reference
from tsr_controller.control_law import Gains, TrackingController, linearized_closed_loop
from tsr_plant import scenario
from tsr_plant.integrator import Stepper

REF = simulated_reference(200.0)


@pytest.mark.parametrize("schedule", ["scheduled", "constant"])
@pytest.mark.parametrize("mode", ["coordinated", "traditional"])
def test_closed_loop_linearization_is_stable_along_the_reference(schedule, mode):
    law = TrackingController(schedule=schedule, mode=mode)
    for k in (0, 20, 200, 1000, 1999):
        eig = np.linalg.eigvals(linearized_closed_loop(law, REF.x[k], REF.u[k]))
        assert eig.real.max() < 0, (k, REF.x[k][0], eig)


class PrintedDistribution(TrackingController):
    """The chapter's printed R_d (F_Bz = +cos(phi - theta) v_theta) with the law's sign."""

    def command(self, x, x_ref, u_ref):
        out = super().command(x, x_ref, u_ref)
        out.u_unsaturated[2] = 2 * u_ref[2] - out.u_unsaturated[2]  # u*_z - (-cos) v_theta -> u*_z - cos v_theta
        return out


def test_printed_distribution_matrix_destabilizes_the_theta_loop():
    law = PrintedDistribution(mode="traditional")
    eig = np.linalg.eigvals(linearized_closed_loop(law, REF.x[1000], REF.u[1000]))
    assert eig.real.max() > 0


def track(law, x0, duration):
    step = Stepper(dt=0.1, substeps=10)
    x, errs, saturated = x0.copy(), [], 0
    for k in range(int(round(duration / 0.1))):
        x_ref, u_ref = REF.sample(k * 0.1)
        out = law.command(x, x_ref, u_ref)
        saturated += out.saturated.any()
        x = step.step(x, out.u)
        errs.append(x - REF.sample((k + 1) * 0.1)[0])
    return np.array(errs), saturated


@pytest.mark.parametrize("mode", ["coordinated", "traditional"])
def test_errors_from_the_chapter_deviations_decay(mode):
    errs, _ = track(TrackingController(mode=mode), scenario.initial_state(deviation=True), 200.0)
    assert abs(errs[0, 0]) > 0.05 and abs(errs[0, 2]) > 0.05
    assert np.all(np.abs(errs[-1, [0, 2]]) < 1e-3 * np.abs(errs[0, [0, 2]]))
    assert np.max(np.abs(errs[:, 4])) < math.radians(2.0)  # attitude stays near its reference


def test_coordinated_mode_disturbs_attitude_less():
    x0 = scenario.initial_state(deviation=True)
    coord, _ = track(TrackingController(mode="coordinated"), x0, 60.0)
    trad, _ = track(TrackingController(mode="traditional"), x0, 60.0)
    assert np.max(np.abs(coord[:, 4])) < 0.7 * np.max(np.abs(trad[:, 4]))


def test_output_is_saturated_to_plant_limits():
    law = TrackingController()
    x = REF.x[500].copy()
    x[0] += 50.0
    x[2] += 0.5
    out = law.command(x, REF.x[500], REF.u[500])
    lo, hi = scenario.PLANT_LIMITS.lower, scenario.PLANT_LIMITS.upper
    assert np.all(out.u >= lo) and np.all(out.u <= hi)
    assert out.saturated[0] and out.saturated[1:3].any()
    assert np.any(out.u_unsaturated != out.u)


def test_bad_gains_and_options_are_refused():
    with pytest.raises(ValueError, match="k_pl"):
        Gains(k_pl=-1.0)
    with pytest.raises(ValueError, match="schedule"):
        TrackingController(schedule="adaptive")
