"""Tether-aware guidance: the robot flies a free-flyer transfer and the reel brakes it while the line is short.

Why (docs/approach.md): a long paid-out string bows by hundreds of metres at centinewton tensions, and
through a bowed line the reel's braking does not reach the robot (the bow takes it up first, then snaps).
While the line is short it is straight (bow ~ q l^2 / 8T), so the reel is a fuel-free brake there: at the
start the robot moves along the line (+x) at 10 m/s, exactly the velocity component the transfer must remove.

Planning model (orbital frame, Cartesian, SI): robot a point of mass m_B at C,
    m_B (r'' - drift(r, r')) = F - T r/|r|          (drift: the CW terms, cw.cw_drift)
controls: thrust F (world, |F| <= thrust_max so any attitude keeps each body axis within it) and the
line tension at C, T, with  T_floor <= T <= T_floor + (T_brake - T_floor) / (1 + (|r| / l_brake)^4):
braking allowed only while the line is short. Passive reel: r . r' >= 0. Start: the scenario state; end:
the capture point at rest. Cost: integral of |F|^2 / 2 (the chapter's energy cost) + a small smoothing of T; or, with
cost="fuel", the body-axis fuel integral |F_along| + |F_across| (+ small regularising terms, docs/approach.md sec. 13).
The reel's set-point is the planned tension (optionally plus the straight line's deceleration, measured
worse), its feed-forward the plan's range acceleration. Trapezoidal collocation on a grid refined at the start; IPOPT.
"""
from __future__ import annotations

import dataclasses
import math
import time

import casadi as ca
import numpy as np

from . import laws
from .controller import GUIDANCE_COSTS, ApproachConfigError
from .cw import MinEnergyTransfer, cw_drift


@dataclasses.dataclass(frozen=True)
class BrakeGuidanceConfig:
    tension_floor_N: float = 0.05  # T at C >= this (the line stays taut)
    tension_brake_N: float = 0.3  # braking tension allowed while the line is short [N]
    brake_length_m: float = 300.0  # |PC| at which the allowed braking tension has fallen half-way [m]
    thrust_max_N: float = 0.15  # |F| in the plan (plant: 0.2 per body axis; the rest is for feedback)
    intervals: int = 200
    fine_time_s: float = 60.0  # a third of the intervals on the first fine_time_s
    max_iter: int = 3000
    # "energy": integral |F|^2/2 (the chapter's); "fuel": integral |F_along| + |F_across| (the thrust the robot pays
    # on its body axes, x along the chord, where the attitude law points it) + fuel_energy_weight * |F|^2/(2 F_max)
    # + fuel_rate_weight * |F'|^2 (regularity), solved from the energy plan as its initial guess
    cost: str = "energy"
    fuel_energy_weight: float = 0.05  # [1]: the energy term relative to the L1 term at the thrust bound
    fuel_rate_weight: float = 1.0  # [s^2 / N]: weight of integral |F'|^2 dt, smooths the bang-off-bang switches
    # range rate >= range_rate_slope_m_s2 * (t_f - t): the reel pays out until t_f. Without it the fuel plan lets the
    # line brake the robot, arrives early and holds at rest against the line (400 s: from 337 s), where on the string
    # the line swings taut (docs/approach.md section 16). None: 0 for the energy cost, FUEL_RANGE_RATE_SLOPE for fuel
    range_rate_slope_m_s2: float | None = None
    # weight of integral T'^2 dt [s^2/N: N s per (N/s)^2 s], the end of the early braking ramps over ~10 s instead of
    # ~2 s (the fuel plan's, with 1e-2: the C end went slack and snapped, docs/approach.md section 16).
    # None: 1e-2 for the energy cost, FUEL_TENSION_RATE_WEIGHT for fuel
    tension_rate_weight: float | None = None

    def __post_init__(self):
        if self.cost not in GUIDANCE_COSTS:
            raise ApproachConfigError(f"guidance cost {self.cost!r} not in {GUIDANCE_COSTS}")
        if self.tension_rate_weight is None:
            object.__setattr__(self, "tension_rate_weight", FUEL_TENSION_RATE_WEIGHT if self.cost == "fuel" else 1e-2)
        if self.range_rate_slope_m_s2 is None:
            object.__setattr__(self, "range_rate_slope_m_s2", FUEL_RANGE_RATE_SLOPE if self.cost == "fuel" else 0.0)
        for name, lo, hi in (("range_rate_slope_m_s2", 0.0, 1.0), ("tension_floor_N", 0.0, 10.0),
                             ("tension_brake_N", 0.0, 10.0), ("brake_length_m", 1e-3, 1e7),
                             ("thrust_max_N", 1e-6, 100.0),
                             ("fine_time_s", 0.0, 1e5), ("fuel_energy_weight", 0.0, 1e3),
                             ("fuel_rate_weight", 0.0, 1e6), ("tension_rate_weight", 0.0, 1e6)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not lo <= v <= hi:
                raise ApproachConfigError(f"{name}={v!r} must be a number in [{lo:g}, {hi:g}]")
        if self.tension_brake_N < self.tension_floor_N:
            raise ApproachConfigError(f"tension_brake_N={self.tension_brake_N} must be >= tension_floor_N="
                                      f"{self.tension_floor_N}")
        for name, lo in (("intervals", 6), ("max_iter", 1)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise ApproachConfigError(f"{name}={v!r} must be an integer >= {lo}")


FUEL_RANGE_RATE_SLOPE = 0.005  # [m/s^2] the fuel plan's default range_rate_slope_m_s2
FUEL_TENSION_RATE_WEIGHT = 1.0  # the fuel plan's default tension_rate_weight


class GuidanceError(RuntimeError):
    """The guidance OCP has no solution; the message says why."""


def _grid(t_f: float, g: BrakeGuidanceConfig) -> np.ndarray:
    n_fine = max(2, g.intervals // 3)
    t_fine = min(g.fine_time_s, 0.4 * t_f)
    fine = np.linspace(0.0, 1.0, n_fine + 1) ** 1.5 * t_fine
    return np.concatenate([fine, np.linspace(t_fine, t_f, g.intervals - n_fine + 1)[1:]])


def plan(t_f: float, r0, v0, r_f, m_B: float, omega: float, g: BrakeGuidanceConfig = BrakeGuidanceConfig(),
         initial=None, tension_start_N: float | None = None, force_bias_N=None) -> dict:
    """The braking plan over [0, t_f] (t_f here: the horizon; the dynamics are time-invariant, so a replan from
    time t0 is this plan shifted by t0). initial: an optional warm start, a callable grid_times -> (x 4xK,
    F 2xK, T K) (default: the free-flyer transfer); tension_start_N: pins T at the start (clipped to its bounds);
    force_bias_N: a constant world force (x, z) [N] on the robot besides F and the planned line pull (default 0)."""
    bias = np.zeros(2) if force_bias_N is None else np.asarray(force_bias_N, float)
    solve_before_s = 0.0  # the continuation's first solve, counted in solve_s
    if g.cost == "fuel" and initial is None:  # continuation: the energy plan is the fuel problem's initial guess
        first = plan(t_f, r0, v0, r_f, m_B, omega, dataclasses.replace(g, cost="energy"),
                     tension_start_N=tension_start_N, force_bias_N=force_bias_N)
        initial = lambda tg: (first["x"], first["F"], first["T"])  # noqa: E731 (same grid: same config)
        solve_before_s = first["solve_s"]
    tg = _grid(t_f, g)
    n = tg.size - 1
    opti = ca.Opti()
    X = opti.variable(4, n + 1)  # x, z, v_x, v_z
    F = opti.variable(2, n + 1)  # thrust, world
    T = opti.variable(1, n + 1)  # tension at C
    w = omega

    def f(xk, fk, tk):
        r, v = xk[:2], xk[2:]
        rn = ca.sqrt(ca.sumsqr(r))
        drift = ca.vertcat(2 * w * v[1], -2 * w * v[0] + 3 * w**2 * r[1])
        return ca.vertcat(v, drift + (fk - tk * r / rn + bias) / m_B), rn

    fuel = g.cost == "fuel"
    if fuel:
        S = opti.variable(2, n + 1)  # slacks: S >= |F along the chord|, |F across it| (the body axes' thrust)
    fs, l1, cost = [], [], 0
    for k in range(n + 1):
        fk, rn = f(X[:, k], F[:, k], T[0, k])
        fs.append(fk)
        cap = g.tension_floor_N + (g.tension_brake_N - g.tension_floor_N) / (1 + (rn / g.brake_length_m) ** 4)
        opti.subject_to(opti.bounded(g.tension_floor_N, T[0, k], cap))
        opti.subject_to(ca.sumsqr(F[:, k]) <= g.thrust_max_N**2)
        opti.subject_to(ca.dot(X[:2, k], X[2:, k]) >= g.range_rate_slope_m_s2 * float(t_f - tg[k]) * rn)
        e = X[:2, k] / rn
        f_along = e[0] * F[0, k] + e[1] * F[1, k]
        f_across = -e[1] * F[0, k] + e[0] * F[1, k]
        if fuel:
            opti.subject_to(opti.bounded(-S[0, k], f_along, S[0, k]))
            opti.subject_to(opti.bounded(-S[1, k], f_across, S[1, k]))
            l1.append(S[0, k] + S[1, k])
        else:
            l1.append(ca.fabs(f_along) + ca.fabs(f_across))
    l1_integral = 0
    for k in range(n):
        h = float(tg[k + 1] - tg[k])
        opti.subject_to(X[:, k + 1] == X[:, k] + h / 2 * (fs[k] + fs[k + 1]))
        energy = h / 4 * (ca.sumsqr(F[:, k]) + ca.sumsqr(F[:, k + 1]))
        l1_integral += h / 2 * (l1[k] + l1[k + 1])
        if fuel:
            cost += h / 2 * (l1[k] + l1[k + 1]) + g.fuel_energy_weight / g.thrust_max_N * energy
            cost += g.fuel_rate_weight * h * ca.sumsqr((F[:, k + 1] - F[:, k]) / h)
        else:
            cost += energy
        cost += g.tension_rate_weight * h * ((T[0, k + 1] - T[0, k]) / h) ** 2
    opti.subject_to(X[:, 0] == np.r_[r0, v0])
    if tension_start_N is not None:
        rn0 = float(np.hypot(*r0))
        cap0 = g.tension_floor_N + (g.tension_brake_N - g.tension_floor_N) / (1 + (rn0 / g.brake_length_m) ** 4)
        opti.subject_to(T[0, 0] == min(max(float(tension_start_N), g.tension_floor_N), cap0))
    opti.subject_to(X[:, n] == np.r_[r_f, 0.0, 0.0])
    opti.minimize(cost)
    if initial is None:
        guess = MinEnergyTransfer(np.r_[r0, v0], np.r_[r_f, 0.0, 0.0], t_f, omega)
        gs = [guess.sample(float(t)) for t in tg]
        opti.set_initial(X, np.array([np.r_[a[0], a[1]] for a in gs]).T)
        opti.set_initial(F, np.clip(np.array([m_B * a[2] for a in gs]).T, -g.thrust_max_N / 2, g.thrust_max_N / 2))
        opti.set_initial(T, g.tension_floor_N)
    else:
        x_i, f_i, t_i = initial(tg)
        opti.set_initial(X, x_i)
        opti.set_initial(F, f_i)
        opti.set_initial(T, np.reshape(t_i, (1, -1)))
    if fuel:  # the slacks at |F| per chord axis of the initial guess
        x0, f0 = np.asarray(opti.debug.value(X, opti.initial())), np.asarray(opti.debug.value(F, opti.initial()))
        e0 = x0[:2] / np.linalg.norm(x0[:2], axis=0)
        opti.set_initial(S, np.abs(np.array([e0[0] * f0[0] + e0[1] * f0[1], -e0[1] * f0[0] + e0[0] * f0[1]])) + 1e-4)
    opti.solver("ipopt", {"print_time": False}, {"max_iter": g.max_iter, "print_level": 0, "sb": "yes",
                                                  "tol": 1e-8, "acceptable_tol": 1e-6})
    t0 = time.perf_counter()
    try:
        sol = opti.solve()
    except RuntimeError:
        raise GuidanceError(f"tether-aware guidance OCP failed: {opti.return_status()} (t_f={t_f} s)") from None
    return {"t": tg, "x": np.array(sol.value(X)), "F": np.array(sol.value(F)),
            "T": np.array(sol.value(T)).ravel(), "xdot": np.array([np.array(sol.value(v)).ravel() for v in fs]).T,
            "cost": float(sol.value(cost)), "fuel_chord_axes_Ns": float(sol.value(l1_integral)),
            "solve_s": time.perf_counter() - t0 + solve_before_s,
            "iterations": int(sol.stats()["iter_count"])}


class TetherAwareReference:
    """The braking plan as the controller's reference (laws.Reference at any t; capture hold after t_f)."""

    def __init__(self, cfg, r0, v0, r_f, guidance: BrakeGuidanceConfig | None = None, line_inertia: bool = False):
        self.cfg, self.t_f = cfg, cfg.t_f
        # the reel set-point with the straight line's deceleration term: measured worse (the reel then brakes a
        # bowed line against a slack C end, 9-11 N snaps at C, docs/approach.md); default off: T_P* = T_C*
        self.line_inertia = line_inertia
        p = cfg.params
        self.m, self.w, self.mu = p.m_B, p.omega, p.mu
        self.g = guidance or BrakeGuidanceConfig(tension_floor_N=cfg.tension_ref_N, thrust_max_N=cfg.plan_thrust_max_N,
                                                 cost=cfg.guidance_cost)
        self.r_f = np.asarray(r_f, float)
        self.solution = s = plan(cfg.t_f, r0, v0, r_f, p.m_B, p.omega, self.g)
        self._t, self._x, self._xd = s["t"], s["x"], s["xdot"]
        self._f, self._tc = s["F"], s["T"]

    def _interp(self, t: float):
        tt = self._t
        k = int(np.clip(np.searchsorted(tt, t, side="right") - 1, 0, tt.size - 2))
        h = tt[k + 1] - tt[k]
        s = (t - tt[k]) / h
        da, db = self._xd[:, k], self._xd[:, k + 1]
        x = self._x[:, k] + h * (s * da + s**2 / 2 * (db - da))  # the trapezoid's quadratic interpolant
        xd = da + s * (db - da)
        return x, xd, (1 - s) * self._f[:, k] + s * self._f[:, k + 1], float((1 - s) * self._tc[k] + s * self._tc[k + 1])

    def at(self, t: float) -> laws.Reference:
        if t >= self.t_f:
            r, v = self.r_f.copy(), np.zeros(2)
            t_c = self.g.tension_floor_N
            line = -t_c * r / np.linalg.norm(r)
            return laws.Reference(r, v, self.m * (-cw_drift(r, v, self.w)) - line, line, t_c, 0.0)
        x, xd, thrust, t_c = self._interp(max(t, 0.0))
        r, v, a = x[:2], x[2:], xd[2:]
        rn = float(np.linalg.norm(r))
        e = r / rn
        vr = float(e @ v)
        range_acc = (float(v @ v) - vr**2) / rn + float(e @ a)
        # tension at P of a straight line moving with C (as Plant.tether_state for straight variants)
        th_dot = float(r[1] * v[0] - r[0] * v[1]) / rn**2
        sin_th = -r[1] / rn
        t_p = t_c - self.line_inertia * self.mu * (range_acc * rn - (th_dot**2 - 2 * self.w * th_dot + 3 * self.w**2 * sin_th**2)
                               * rn**2 / 2)
        return laws.Reference(r, v, thrust, -t_c * e, max(t_p, self.g.tension_floor_N), range_acc)
