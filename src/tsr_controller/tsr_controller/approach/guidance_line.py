"""Straight-line guidance (measured, it fails on the string: docs/approach.md): a bow-aware OCP.

Planning model (SI units, orbital frame, polar coordinates of C: l = |PC|, theta as README):
  robot, a point of mass m_B at C, thrust F = F_r e + F_t e_theta, line force -T_C e (a string: no shear)
      m_B (A . e)       = F_r - T_C        A = maneuvering acceleration of C (CW frame, docs/truth_plant.md)
      m_B (A . e_theta) = F_t
  the line straight and inextensible (l'' = l0''), its material sliding out at l' and turning with theta;
  tension at the reel from its radial balance (as Plant.tether_state for straight variants)
      T_P = T_C - mu (l0'' l - (theta'^2 - 2 w theta' + 3 w^2 sin^2 theta) l^2 / 2).
  a string stays straight only if its own transverse load is small: per unit mass the material at s needs
      q(s) = s a + b,  a = theta'' - 3 w^2 sin(theta) cos(theta),  b = 2 l' (theta' - w)
  (no transverse force at all when the line turns with the inertial frame, theta' = w); under tension T the
  bow from that load is at most  mu (|a| l^3 / (9 sqrt 3) + |b| l^2 / 8) / T,  which the plan keeps <= bow_max.
Constraints: T_C in [T_floor, T_max], T_P <= T_max, l' >= 0 (passive reel), deploy and thrust limits (with
margin for feedback), start at the scenario state, end at the capture point at rest. Cost: integral of
(F_r^2 + F_t^2) / 2 (the chapter's energy cost). Trapezoidal collocation on a graded grid (fine while the line
is short and the robot turns), IPOPT.
"""
from __future__ import annotations

import dataclasses
import math
import time

import casadi as ca
import numpy as np

from . import laws
from .cw import cw_drift


@dataclasses.dataclass(frozen=True)
class GuidanceConfig:
    tension_floor_N: float = 0.05  # T_C >= this along the whole flight
    tension_max_N: float = 1.0  # T_C, T_P <= this (snap-load margin to the 2 N target)
    bow_max_m: float = math.inf  # bound on the planned line's bow (inf: none)
    bow_weight: float = 1e-5  # cost of the planned bow, integral of w (bow / 1 m)^2 dt next to the thrust's [N^2]
    thrust_max_N: float = 0.15  # |F_r|, |F_t| in the plan (plant: 0.2; the rest is for feedback)
    deploy_accel_min: float = -0.15  # plan limits [m/s^2] (plant: -0.2, 0.1)
    deploy_accel_max: float = 0.08
    intervals: int = 160  # collocation intervals
    fine_fraction: float = 0.35  # share of intervals spent on the first fine_time_s
    fine_time_s: float = 30.0
    max_iter: int = 3000


class GuidanceError(RuntimeError):
    """The guidance OCP has no solution; the message says why."""


def _grid(t_f: float, g: GuidanceConfig) -> np.ndarray:
    n_fine = max(2, int(g.intervals * g.fine_fraction))
    t_fine = min(g.fine_time_s, 0.3 * t_f)
    # geometric refinement toward t = 0 in the fine part (the first metres of line)
    s = np.linspace(0.0, 1.0, n_fine + 1) ** 1.6 * t_fine
    rest = np.linspace(t_fine, t_f, g.intervals - n_fine + 1)[1:]
    return np.concatenate([s, rest])


def _polar_frames(th):
    e = ca.vertcat(ca.cos(th), -ca.sin(th))
    e_th = ca.vertcat(-ca.sin(th), -ca.cos(th))
    return e, e_th


def plan(t_f: float, x0, x_f, m_B: float, mu: float, omega: float, g: GuidanceConfig = GuidanceConfig()) -> dict:
    """Solve the OCP; x0, x_f = [l, l', theta, theta'] (C in polar coordinates). Returns the solution on the grid."""
    tg = _grid(t_f, g)
    n = tg.size - 1
    opti = ca.Opti()
    bow_cap = opti.parameter()  # hard bound on the planned bow [m], tightened after a first solve
    X = opti.variable(4, n + 1)  # l, l_dot, theta, theta_dot
    U = opti.variable(3, n + 1)  # l0_ddot, F_r, F_t  (piecewise linear)
    w = omega

    def accel(x, u):
        """(l'', theta'', T_C, T_P, bow) of the planning model at one node."""
        l, ld, th, thd = x[0], x[1], x[2], x[3]
        ldd, f_r, f_t = u[0], u[1], u[2]
        e, e_th = _polar_frames(th)
        r = l * e
        v = ld * e + l * thd * e_th
        c = ca.vertcat(-2 * w * v[1], 2 * w * v[0] - 3 * w**2 * r[1])  # A = acc + c
        # transverse: m_B (l th'' + 2 l' th' + c.e_th) = F_t
        thdd = (f_t / m_B - ca.dot(c, e_th) - 2 * ld * thd) / l
        # radial: m_B (l'' - l th'^2 + c.e) = F_r - T_C
        t_c = f_r - m_B * (ldd - l * thd**2 + ca.dot(c, e))
        t_p = t_c - mu * (ldd * l - (thd**2 - 2 * w * thd + 3 * w**2 * ca.sin(th) ** 2) * l**2 / 2)
        a = thdd - 3 * w**2 * ca.sin(th) * ca.cos(th)
        b = 2 * ld * (thd - w)
        eps = 1e-9
        load = mu * (ca.sqrt(a**2 + eps) * l**3 / (9 * math.sqrt(3)) + ca.sqrt(b**2 + eps) * l**2 / 8)
        return ca.vertcat(ld, ldd, thd, thdd), t_c, t_p, load

    cost = 0
    fs, tcs, tps, loads = [], [], [], []
    for k in range(n + 1):
        f, t_c, t_p, load = accel(X[:, k], U[:, k])
        fs.append(f)
        tcs.append(t_c)
        tps.append(t_p)
        loads.append(load)
        opti.subject_to(opti.bounded(g.tension_floor_N, t_c, g.tension_max_N))
        opti.subject_to(opti.bounded(g.tension_floor_N, t_p, g.tension_max_N))
        if k > 0:
            opti.subject_to(load <= bow_cap * t_c)
    for k in range(n):
        h = float(tg[k + 1] - tg[k])
        opti.subject_to(X[:, k + 1] == X[:, k] + h / 2 * (fs[k] + fs[k + 1]))
        cost += h / 2 * (ca.sumsqr(U[1:, k]) + ca.sumsqr(U[1:, k + 1])) / 2
        cost += 1e-3 * h * ((U[0, k + 1] - U[0, k]) / h) ** 2  # smooth reel command
        cost += g.bow_weight * h / 2 * ((loads[k] / tcs[k]) ** 2 + (loads[k + 1] / tcs[k + 1]) ** 2)
    opti.subject_to(X[:, 0] == np.asarray(x0, float))
    opti.subject_to(X[:, n] == np.asarray(x_f, float))
    opti.subject_to(X[1, :] >= 0)
    opti.subject_to(X[0, :] >= 0.5)
    opti.subject_to(opti.bounded(g.deploy_accel_min, U[0, :], g.deploy_accel_max))
    opti.subject_to(opti.bounded(-g.thrust_max_N, U[1:, :], g.thrust_max_N))
    opti.minimize(cost)
    # initial guess: C on a straight path in (l, theta), the turn done in the first fine_time_s
    s = tg / t_f
    l_guess = x0[0] + (x_f[0] - x0[0]) * (3 * s**2 - 2 * s**3) * 0 + (x_f[0] - x0[0]) * np.sin(s * math.pi / 2)
    opti.set_initial(X[0, :], np.maximum(l_guess, x0[0]))
    opti.set_initial(X[1, :], np.gradient(l_guess, tg).clip(0))
    opti.set_initial(X[2, :], x_f[2] * np.minimum(1.0, tg / max(g.fine_time_s, 1.0)) ** 0.5)
    opti.set_initial(X[3, :], 0.0)
    opti.set_initial(U[0, :], np.gradient(np.gradient(l_guess, tg), tg))
    opti.set_initial(U[1, :], 0.1)
    opti.solver("ipopt", {"print_time": False}, {"max_iter": g.max_iter, "print_level": 0, "sb": "yes",
                                                  "tol": 1e-7, "acceptable_tol": 1e-5})
    t0 = time.perf_counter()
    opti.set_value(bow_cap, 1e7)
    try:
        sol = opti.solve()
        if math.isfinite(g.bow_max_m):  # continuation: from the penalised plan to the bounded one
            opti.set_initial(sol.value_variables())
            opti.set_value(bow_cap, g.bow_max_m)
            sol = opti.solve()
    except RuntimeError as exc:
        raise GuidanceError(f"tether-aware guidance OCP failed: {opti.return_status()} "
                            f"(bow_max_m={g.bow_max_m}, t_f={t_f})") from None
    x, u = np.array(sol.value(X)), np.array(sol.value(U))
    f = np.array([np.array(sol.value(fk)).ravel() for fk in fs]).T
    return {"t": tg, "x": x, "u": u, "xdot": f, "tension_C": np.array([float(sol.value(v)) for v in tcs]),
            "tension_P": np.array([float(sol.value(v)) for v in tps]),
            "bow_m": np.array([float(sol.value(v)) for v in loads]) / np.maximum(
                np.array([float(sol.value(v)) for v in tcs]), 1e-9),
            "cost": float(sol.value(cost)), "solve_s": time.perf_counter() - t0,
            "iterations": int(sol.stats()["iter_count"])}


class StraightLineReference:
    """The straight-line plan as the controller's reference (laws.Reference at any t; capture hold after t_f)."""

    def __init__(self, cfg, r0, v0, r_f, guidance: GuidanceConfig | None = None):
        self.cfg, self.t_f = cfg, cfg.t_f
        p = cfg.params
        self.m, self.w = p.m_B, p.omega
        self.g = guidance or GuidanceConfig(tension_floor_N=cfg.tension_ref_N)
        r0, v0 = np.asarray(r0, float), np.asarray(v0, float)
        l0 = float(np.linalg.norm(r0))
        th0 = math.atan2(-r0[1], r0[0])
        e0, eth0 = np.array([math.cos(th0), -math.sin(th0)]), np.array([-math.sin(th0), -math.cos(th0)])
        x0 = [l0, float(v0 @ e0), th0, float(v0 @ eth0) / l0]
        l_f, th_f = math.hypot(*r_f), math.atan2(-r_f[1], r_f[0])
        self.r_f = np.asarray(r_f, float)
        self.solution = plan(cfg.t_f, x0, [l_f, 0.0, th_f, 0.0], p.m_B, p.mu, p.omega, self.g)
        s = self.solution
        self._t = s["t"]
        self._x, self._xd, self._u = s["x"], s["xdot"], s["u"]
        self._tp = s["tension_P"]
        self._tc = s["tension_C"]

    def _interp(self, t: float):
        tt = self._t
        k = int(np.clip(np.searchsorted(tt, t, side="right") - 1, 0, tt.size - 2))
        h = tt[k + 1] - tt[k]
        s = (t - tt[k]) / h
        xa, xb, da, db = self._x[:, k], self._x[:, k + 1], self._xd[:, k], self._xd[:, k + 1]
        # the trapezoid's own interpolant: x quadratic (x' linear between nodes)
        x = xa + h * (s * da + s**2 / 2 * (db - da))
        xd = da + s * (db - da)
        lin = lambda arr: (1 - s) * arr[..., k] + s * arr[..., k + 1]  # noqa: E731
        return x, xd, lin(self._u), float(lin(self._tc)), float(lin(self._tp))

    def at(self, t: float) -> laws.Reference:
        if t >= self.t_f:
            r, v = self.r_f.copy(), np.zeros(2)
            t_floor = self.g.tension_floor_N
            e = r / np.linalg.norm(r)
            line = -t_floor * e
            return laws.Reference(r, v, self.m * (-cw_drift(r, v, self.w)) - line, line, t_floor, 0.0)
        x, xd, u, t_c, t_p = self._interp(max(t, 0.0))
        l, ld, th, thd = x
        e, e_th = np.array([math.cos(th), -math.sin(th)]), np.array([-math.sin(th), -math.cos(th)])
        r = l * e
        v = ld * e + l * thd * e_th
        line = -t_c * e
        thrust = u[1] * e + u[2] * e_th  # the plan's thrust (robot Newton: m_B A = F + line)
        return laws.Reference(r, v, thrust, line, t_p, float(u[0]))
