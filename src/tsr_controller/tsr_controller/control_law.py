"""The tracking law u = u* - R_d K_PD (x - x*) (eq. 5.35 with signs fixed), pure numpy.

Loops (chapter section 5.2.3):
  l loop      v_l     = k_pl  dl     + k_dl  dl_dot          -> l_ddot0        [m/s^2]
  theta loop  v_theta = k_pth dtheta + k_dth dtheta_dot      -> F_Bx, F_Bz     [N]
  phi loop    v_phi   = k_pph dphi   + k_dph dphi_dot        -> F_M            [N]
R_d distributes the theta-loop force along the tether-normal: F_Bx = sin(phi - theta) v_theta,
F_Bz = -cos(phi - theta) v_theta, so the generalized force on theta is exactly v_theta (the printed
R_d has +cos, which reverses the loop for small phi - theta).
Gain schedules: "constant" (the chapter's fixed gains) or "scheduled": the theta gains scale with
the loop inertia m* l = (m_B + mu l / 3) l to keep its natural frequency and damping.
Modes: "coordinated" adds to F_M what keeps phi_ddot free of the theta- and l-loop feedback
(decoupling through the 2x2 mass matrix of eqs. 5.27-5.28); "traditional" closes the position and
attitude loops separately, without that compensation.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from tsr_plant import model, scenario

SCHEDULES = ("constant", "scheduled")
MODES = ("coordinated", "traditional")


@dataclasses.dataclass(frozen=True)
class Gains:
    """PD gains. theta gains are per unit loop inertia when scheduled (then [1/s^2] and [1/s])."""

    k_pl: float = 0.25  # [1/s^2]
    k_dl: float = 1.0  # [1/s]
    k_pth: float = 0.09  # constant: [N/rad]; scheduled: omega_theta^2 [1/s^2]
    k_dth: float = 0.6  # constant: [N s/rad]; scheduled: 2 zeta omega_theta [1/s]
    k_pph: float = 1.4  # [N/rad]
    k_dph: float = 2.8  # [N s/rad]

    def __post_init__(self):
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not math.isfinite(v) or v < 0:
                raise ValueError(f"gain {f.name}={v} must be finite and >= 0 (signs are in the law)")


# Constant gains (the chapter's structure), tuned on the chapter scenario: stiffer ones clip the thrust
# early and disturb the attitude, softer ones are too slow once the tether is long.
CONSTANT_GAINS = Gains(k_pth=20.0, k_dth=35.0)
SCHEDULED_GAINS = Gains(k_pth=0.04, k_dth=0.4)  # omega_theta = 0.2 rad/s, zeta = 1


@dataclasses.dataclass
class ControlOutput:
    u: np.ndarray  # saturated command
    u_unsaturated: np.ndarray
    saturated: np.ndarray  # bool (4,)
    error: np.ndarray  # x - x* (6,)


class TrackingController:
    def __init__(self, gains: Gains | None = None, schedule: str = "scheduled", mode: str = "coordinated",
                 params: model.Params | None = None, limits: scenario.InputLimits = scenario.PLANT_LIMITS):
        if schedule not in SCHEDULES:
            raise ValueError(f"gain schedule {schedule!r} not in {SCHEDULES}")
        if mode not in MODES:
            raise ValueError(f"controller mode {mode!r} not in {MODES}")
        self.schedule, self.mode = schedule, mode
        self.gains = gains or (SCHEDULED_GAINS if schedule == "scheduled" else CONSTANT_GAINS)
        self.params = params or model.Params()
        self.lower, self.upper = limits.lower, limits.upper

    def theta_gains(self, l: float) -> tuple[float, float]:
        g = self.gains
        if self.schedule == "constant":
            return g.k_pth, g.k_dth
        inertia = (self.params.m_B + self.params.mu * l / 3) * l
        return g.k_pth * inertia, g.k_dth * inertia

    def feedback(self, x: np.ndarray, x_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Feedback term -R_d K_PD (x - x*), and the error x - x*."""
        g, p = self.gains, self.params
        e = np.asarray(x, dtype=float) - np.asarray(x_ref, dtype=float)
        k_pth, k_dth = self.theta_gains(float(x[0]))
        v_l = g.k_pl * e[0] + g.k_dl * e[1]
        v_th = k_pth * e[2] + k_dth * e[3]
        v_ph = g.k_pph * e[4] + g.k_dph * e[5]
        s, c = math.sin(x[4] - x[2]), math.cos(x[4] - x[2])
        du = -np.array([v_l, s * v_th, -c * v_th, v_ph])
        if self.mode == "coordinated":
            # make the feedback theta force and deploy acceleration leave phi_ddot unchanged (2x2 mass
            # matrix of eqs. 5.27-5.28): F_M d_M = c f_theta d (m_B / m* - 1) - m_B d s a_l
            f_theta, a_l = -v_th, -v_l
            m_star = p.m_B + p.mu * float(x[0]) / 3
            du[3] += (c * f_theta * p.d * (p.m_B / m_star - 1) - p.m_B * p.d * s * a_l) / p.d_M
        return du, e

    def command(self, x, x_ref, u_ref) -> ControlOutput:
        du, e = self.feedback(x, x_ref)
        u_raw = np.asarray(u_ref, dtype=float) + du
        u = np.clip(u_raw, self.lower, self.upper)
        return ControlOutput(u, u_raw, u != u_raw, e)


def linearized_closed_loop(controller: TrackingController, x_ref, u_ref, variant="coupled", eps=1e-6):
    """Jacobian of the closed loop x_dot = F(x, u(x)) about (x*, u*), by central differences."""
    n = 6
    a = np.zeros((n, n))
    p = controller.params
    kw = {k: getattr(p, k) for k in model.PARAM_NAMES}
    for i in range(n):
        dx = np.zeros(n)
        dx[i] = eps
        fp = model.xdot(x_ref + dx, controller.command(x_ref + dx, x_ref, u_ref).u_unsaturated, variant, **kw)
        fm = model.xdot(x_ref - dx, controller.command(x_ref - dx, x_ref, u_ref).u_unsaturated, variant, **kw)
        a[:, i] = (fp - fm) / (2 * eps)
    return a
