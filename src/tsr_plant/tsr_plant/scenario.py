"""The chapter's approach scenario (section 5.3): initial state, capture point, limits. SI units."""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from .model import ModelError, state_from_point_C


@dataclasses.dataclass(frozen=True)
class InputLimits:
    """Box limits on u = [l_ddot0, F_Bx, F_Bz, F_M]."""

    deploy_accel_min: float
    deploy_accel_max: float
    thrust_max: float  # |F_Bx|, |F_Bz|, |F_M| <= thrust_max [N]

    def __post_init__(self):
        vals = (self.deploy_accel_min, self.deploy_accel_max, self.thrust_max)
        if not all(math.isfinite(v) for v in vals):
            raise ModelError(f"input limits must be finite, got {vals}")
        if self.deploy_accel_min > self.deploy_accel_max:
            raise ModelError(f"deploy acceleration limits: min {self.deploy_accel_min} > max {self.deploy_accel_max}")
        if self.thrust_max <= 0:
            raise ModelError(f"thrust_max={self.thrust_max} must be > 0")

    @property
    def lower(self) -> np.ndarray:
        return np.array([self.deploy_accel_min, -self.thrust_max, -self.thrust_max, -self.thrust_max])

    @property
    def upper(self) -> np.ndarray:
        return np.array([self.deploy_accel_max, self.thrust_max, self.thrust_max, self.thrust_max])


# Plant (actuator) limits, and the tighter planning limits that leave margin for feedback.
PLANT_LIMITS = InputLimits(-0.2, 0.1, 0.2)
PLANNING_LIMITS = InputLimits(-0.2, -0.02, 0.15)
ATTITUDE_BOUND_RAD = math.radians(1.0)  # |phi| <= 1 deg while planning

INITIAL_LENGTH_M = 1.0
INITIAL_DEPLOY_RATE_MPS = 10.0
CAPTURE_POINT_XZ_M = (1000.0, -1000.0)  # point C at capture, orbital frame (x along-track, z to Earth)
DEVIATION_LENGTH_M = 0.1  # chapter's initial deviations for the closed-loop test
DEVIATION_ANGLE_RAD = math.radians(5.0)
DEVIATION_ANGLE_RANGE_DEG = (-45.0, 45.0)  # accepted initial theta deviations (tsr-sil, campaigns, plant node)

# The control period: the plant's state / command grid and the controller's hold. The one place it is set;
# rates in Hz (tsr-sil --rate, campaign rate_hz) are derived from it.
CONTROL_PERIOD_S = 0.1
CONTROL_PERIOD_RANGE_S = (1e-3, 10.0)
CONTROL_RATE_HZ = 1.0 / CONTROL_PERIOD_S
CONTROL_RATE_RANGE_HZ = (1.0 / CONTROL_PERIOD_RANGE_S[1], 1.0 / CONTROL_PERIOD_RANGE_S[0])


def initial_state(deviation: bool = False) -> np.ndarray:
    """x0 = [1 m, 10 m/s, 0, 0, 0, 0]; with deviation l0 = 1.1 m and theta0 = 5 deg (C at (1.0958, -0.0959) m)."""
    x0 = np.array([INITIAL_LENGTH_M, INITIAL_DEPLOY_RATE_MPS, 0.0, 0.0, 0.0, 0.0])
    if deviation:
        x0[0] += DEVIATION_LENGTH_M
        x0[2] += DEVIATION_ANGLE_RAD
    return x0


def final_state() -> np.ndarray:
    """x_f: C at the capture point, at rest, robot attitude phi = 0 and not rotating."""
    l_f, th_f = state_from_point_C(*CAPTURE_POINT_XZ_M)
    return np.array([l_f, 0.0, th_f, 0.0, 0.0, 0.0])
