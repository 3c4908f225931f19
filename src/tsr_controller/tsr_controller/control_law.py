"""The tracking law u = u* - R_d K_PD (x - x*) (eq. 5.35 with signs fixed): one implementation, on Python floats.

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
    """The law. One implementation, `command_tuple`, on Python floats (it runs every control period of every
    run: a 6-vector through numpy would cost ~1 us per operation); `command` is the same with arrays."""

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
        self._lo = tuple(float(v) for v in self.lower)
        self._hi = tuple(float(v) for v in self.upper)
        g, p = self.gains, self.params  # frozen: read once, not every period
        self._gains = (g.k_pl, g.k_dl, g.k_pth, g.k_dth, g.k_pph, g.k_dph)
        self._body = (p.m_B, p.mu, p.d, p.d_M)
        self._scheduled, self._coordinated = schedule == "scheduled", mode == "coordinated"

    def command_tuple(self, x, x_ref, u_ref) -> tuple[tuple, tuple, tuple, tuple]:
        """(u, u_unsaturated, saturated, error) as tuples, for x, x* (6 floats each) and u* (4 floats)."""
        k_pl, k_dl, k_pth, k_dth, k_pph, k_dph = self._gains
        m_B, mu, d, d_M = self._body
        e0, e1, e2, e3, e4, e5 = (x[0] - x_ref[0], x[1] - x_ref[1], x[2] - x_ref[2], x[3] - x_ref[3],
                                  x[4] - x_ref[4], x[5] - x_ref[5])
        l = x[0]
        m_star = m_B + mu * l / 3  # the theta loop's mass; its inertia is m* l
        if self._scheduled:  # keep the theta loop's natural frequency and damping as l grows
            k_pth, k_dth = k_pth * (m_star * l), k_dth * (m_star * l)
        v_l = k_pl * e0 + k_dl * e1  # l loop      -> l_ddot0
        v_th = k_pth * e2 + k_dth * e3  # theta loop  -> F_Bx, F_Bz along the tether normal (R_d)
        v_ph = k_pph * e4 + k_dph * e5  # phi loop    -> F_M
        s, c = math.sin(x[4] - x[2]), math.cos(x[4] - x[2])
        du3 = -v_ph
        if self._coordinated:
            # make the feedback theta force and deploy acceleration leave phi_ddot unchanged (2x2 mass
            # matrix of eqs. 5.27-5.28): F_M d_M = c f_theta d (m_B / m* - 1) - m_B d s a_l
            f_theta, a_l = -v_th, -v_l
            du3 += (c * f_theta * d * (m_B / m_star - 1) - m_B * d * s * a_l) / d_M
        r0, r1, r2, r3 = u_ref[0] + -v_l, u_ref[1] + -(s * v_th), u_ref[2] + -(-c * v_th), u_ref[3] + du3
        lo, hi = self._lo, self._hi
        # as np.clip: NaN propagates (comparisons with NaN are false), else min(max(v, lo), hi)
        u0 = hi[0] if r0 > hi[0] else (lo[0] if r0 < lo[0] else r0)
        u1 = hi[1] if r1 > hi[1] else (lo[1] if r1 < lo[1] else r1)
        u2 = hi[2] if r2 > hi[2] else (lo[2] if r2 < lo[2] else r2)
        u3 = hi[3] if r3 > hi[3] else (lo[3] if r3 < lo[3] else r3)
        return ((u0, u1, u2, u3), (r0, r1, r2, r3), (u0 != r0, u1 != r1, u2 != r2, u3 != r3),
                (e0, e1, e2, e3, e4, e5))

    def command(self, x, x_ref, u_ref) -> ControlOutput:
        u, raw, sat, e = self.command_tuple(tuple(float(v) for v in x), tuple(float(v) for v in x_ref),
                                            tuple(float(v) for v in u_ref))
        return ControlOutput(np.array(u), np.array(raw), np.array(sat), np.array(e))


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
