"""What the tether-aware approach's guidance and control read each control period (estimation's output).

All in the orbital frame P x z (x along-track, z toward Earth), SI units. Built by
tsr_controller.estimator.LineForceEstimator.step from the relative-navigation and deployer readings.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np


def _array(value, shape, what: str) -> np.ndarray:
    arr = np.array(value, dtype=float)
    if arr.shape != shape:
        raise ValueError(f"approach inputs: {what} must have shape {shape}, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"approach inputs: {what} must be finite, got {arr.tolist()}")
    return arr


@dataclasses.dataclass(frozen=True)
class ApproachInputs:
    """The robot's estimated state and line loads at time t_s."""

    t_s: float  # simulated time the values hold for [s]
    r_C: np.ndarray  # position of the attachment point C relative to P [m], (x, z)
    v_C: np.ndarray  # velocity of C [m/s], (x, z)
    phi: float  # attitude: angle of x_B (C -> B) to x_o [rad]
    phi_dot: float  # attitude rate [rad/s]
    l0: float  # paid-out (unstrained) line length [m]
    l0_dot: float  # pay-out rate [m/s]
    tension_P: float  # line tension at the reel [N]
    force_C: np.ndarray  # estimated line force on the robot at C [N], (x, z)
    force_C_cov: np.ndarray  # its covariance [N^2], 2x2

    def __post_init__(self):
        object.__setattr__(self, "r_C", _array(self.r_C, (2,), "r_C"))
        object.__setattr__(self, "v_C", _array(self.v_C, (2,), "v_C"))
        object.__setattr__(self, "force_C", _array(self.force_C, (2,), "force_C"))
        cov = _array(self.force_C_cov, (2, 2), "force_C_cov")
        symmetric = abs(cov[0, 1] - cov[1, 0]) <= 1e-9 * (abs(cov[0, 0]) + abs(cov[1, 1])) + 1e-15
        if not (symmetric and cov[0, 0] >= 0 and cov[1, 1] >= 0):
            raise ValueError(f"approach inputs: force_C_cov must be a symmetric covariance, got {cov.tolist()}")
        object.__setattr__(self, "force_C_cov", cov)
        for name in ("t_s", "phi", "phi_dot", "l0", "l0_dot", "tension_P"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating)) or not math.isfinite(v):
                raise ValueError(f"approach inputs: {name}={v!r} must be a finite number")
            object.__setattr__(self, name, float(v))
