"""What an approach controller reads, in ONE place (swap perfect truth for the navigation estimator here).

Orbital frame (README): x along-track, z toward Earth, P at the origin. SI units."""
from __future__ import annotations

import dataclasses
import math

import numpy as np


class InputError(ValueError):
    """An ApproachInputs value is not usable; the message says which."""


@dataclasses.dataclass(frozen=True)
class ApproachInputs:
    t: float  # simulated time [s]
    r_C: tuple  # position of the attachment point C (x, z) [m]
    v_C: tuple  # velocity of C (x, z) [m/s]
    phi: float  # attitude: angle of x_B (C -> B) to x_o [rad]
    phi_dot: float  # [rad/s]
    l0: float  # paid-out (unstrained) length at the deployer [m]
    l0_dot: float  # pay-out rate [m/s]
    tension_P: float  # line tension measured at the reel [N]
    line_force_C: tuple | None = None  # force of the line on the robot at C (x, z) [N]; None: not measured
    # the line force the attitude reference follows, if not line_force_C (an estimator's smoothed one) [N]
    attitude_force_C: tuple | None = None

    def check(self) -> str:
        """Why these inputs are unusable ('' if usable)."""
        vals = [self.t, *self.r_C, *self.v_C, self.phi, self.phi_dot, self.l0, self.l0_dot, self.tension_P]
        for f in (self.line_force_C, self.attitude_force_C):
            if f is not None:
                vals += list(f)
        if len(self.r_C) != 2 or len(self.v_C) != 2 or any(
                f is not None and len(f) != 2 for f in (self.line_force_C, self.attitude_force_C)):
            return "r_C, v_C, line_force_C and attitude_force_C need 2 values (x, z)"
        if not all(math.isfinite(v) for v in vals):
            return f"non-finite input at t={self.t}"
        if self.l0 <= 0 or self.l0_dot < 0:
            return f"deployer reading l0={self.l0} m, l0_dot={self.l0_dot} m/s (need l0 > 0, l0_dot >= 0)"
        if math.hypot(*self.r_C) <= 0:
            return "C at the platform (|PC| = 0)"
        return ""


def cartesian_from_polar(y) -> tuple[np.ndarray, np.ndarray]:
    """(r_C, v_C) from the polar measurement y = [l, l_dot, theta, theta_dot, ...] (tsr_plant.sensors)."""
    l, l_dot, th, th_dot = float(y[0]), float(y[1]), float(y[2]), float(y[3])
    e = np.array([math.cos(th), -math.sin(th)])
    e_th = np.array([-math.sin(th), -math.cos(th)])
    return l * e, l_dot * e + l * th_dot * e_th


def from_measurement(t: float, y, l0: float, l0_dot: float, tension_P: float,
                     line_force_C=None) -> ApproachInputs:
    """ApproachInputs from the existing polar sensor output y (6 values) and the deployer readings."""
    r, v = cartesian_from_polar(y)
    lf = None if line_force_C is None else (float(line_force_C[0]), float(line_force_C[1]))
    return ApproachInputs(float(t), (float(r[0]), float(r[1])), (float(v[0]), float(v[1])), float(y[4]),
                          float(y[5]), float(l0), float(l0_dot), float(tension_P), lf)


def truth_line_force(plant) -> tuple[float, float] | None:
    """A perfect load cell at C: the last segment's tension along it (toward the line) [N].

    Reads the truth plant; used by the harness as the stand-in for a sensor/estimator, never by a controller.
    Straight-tether variants: tension along C -> P (the model's tension at C)."""
    b = plant.beads
    if b is None:
        r_c = np.array([plant.x[0] * math.cos(plant.x[2]), -plant.x[0] * math.sin(plant.x[2])])
        tension = plant.tether_state()["tension_C_N"]
        d = -r_c / np.linalg.norm(r_c)
        return float(tension * d[0]), float(tension * d[1])
    prev = b.rb[-1] if b.k >= 1 else np.zeros(2)
    d = prev - b.r_c
    n = float(np.hypot(*d))
    tension = float(b.tension[-1])
    if n <= 0:
        return 0.0, 0.0
    return tension * float(d[0]) / n, tension * float(d[1]) / n
