"""A planning model with the string: a coarse lumped-mass chain in the approach OCP (pure, no ROS).

Physics (orbital CW frame, SI; the truth plant tsr_plant.beads with few beads, docs/chain_ocp.md):
  nodes P (origin, fixed) - beads 1..K - C (robot, mass m_B plus half a segment); K + 1 segments, each holding
  L = l0 / (K + 1) of unstrained line, so the segments grow with the paid-out length l0 and no bead is born.
  The beads are NOT material points: bead j sits at the fixed fraction s_j = j / (K + 1) of the paid-out line.
  Its state is its position r_j and the velocity u_j of the line material passing through it; the material
  slides outward past the bead at (1 - s_j) l0' (unstrained), so
      r_j' = u_j - (1 - s_j) l0' (r_{j+1} - r_{j-1}) / (2 L)          (the line's tangent, central difference)
      u_j' = a_j + (1 - s_j) l0' (u_{j-1} - u_{j+1}) / (2 L)          (the material field seen by a moving point)
      a_j  = (T_j tau_j - T_{j-1} tau_{j-1}) / (mu L) + drift(r_j, u_j)
  with u_0 = l0' tau_0 (the line leaves P radially with the pay-out rate, as in the truth plant's inflow).
  C is a material point: r_C' = u_C, (m_B + mu L/2)(u_C' - drift) = F - T_K tau_K + mu l0'/(2(K+1)) (u_K - u_C)/2
  (the accreted half-segment arrives at the mean velocity of the last segment).
  Segments: Kelvin-Voigt strings T_i = EA (eps_i + alpha eps_i'), eps_i = |r_{i+1} - r_i| / L - 1, with a planning
  EA much softer than the line's (default 200 N vs 3.1e5 N: the true axial modes are far above the plan's time
  scale, the soft EA keeps the collocation well conditioned and costs ~T/EA = 2.5e-4 of extra length at 0.05 N);
  tension >= T_floor on every segment at every collocation point after t = 0 (a string cannot push).
  Reel: passive, l0'' the control within the plant's deploy limits, l0' >= 0.
  Robot: world thrust F, |F| <= thrust_max (a disc: any attitude keeps each body axis within it).
Start: the scenario's start (a straight line at rest strain, moving with it); end: C at the capture point at rest.
Cost: integral |F|^2 / 2 + reg integral l0''^2 (a small smoothing of the reel). Radau IIA (2-stage, L-stable)
collocation (default) or trapezoidal, IPOPT.
"""
from __future__ import annotations

import dataclasses
import json
import math
import time

import casadi as ca
import numpy as np


class ChainOCPError(ValueError):
    """A chain OCP setting is not acceptable; the message says why."""


@dataclasses.dataclass(frozen=True)
class ChainConfig:
    beads: int = 3  # K beads, K + 1 segments
    t_f: float = 230.0  # [s]
    EA_N: float = 200.0  # planning axial stiffness [N] (the line: 3.1e5 N)
    alpha_s: float = 0.01  # Kelvin-Voigt damping [s] (the truth plant's default)
    tension_floor_N: float = 0.05  # every segment, every grid point after t = 0
    thrust_max_N: float = 0.15  # |F| (the plant: 0.2 per body axis; the rest for feedback)
    deploy_accel_min: float = -0.2  # tsr_plant.scenario.PLANT_LIMITS [m/s^2]
    deploy_accel_max: float = 0.1
    # optional ceiling on every segment's tension, the robot-alone guidance's braking window (guidance.py):
    # T <= floor + (brake - floor) / (1 + (l0 / brake_length)^4); None: no ceiling
    tension_brake_N: float | None = None
    brake_length_m: float = 300.0
    deploy_reg: float = 1e-2  # weight of integral l0''^2 [N^2 s^4 / m^2]
    intervals: int = 100  # 200 Radau intervals stall IPOPT at 3000 iterations (K = 1, measured)
    fine_time_s: float = 60.0  # a third of the intervals on the first fine_time_s
    max_iter: int = 3000
    transcription: str = "radau"  # radau (Radau IIA, 2 stages, L-stable) | trapezoid
    m_B: float = 2.0
    mu: float = 0.0045
    omega: float = 0.0011068  # replaced by the scenario's orbit rate in from_scenario()

    def __post_init__(self):
        if isinstance(self.beads, bool) or int(self.beads) != self.beads or not 1 <= int(self.beads) <= 10:
            raise ChainOCPError(f"beads={self.beads!r} must be an integer in [1, 10]")
        if isinstance(self.intervals, bool) or int(self.intervals) != self.intervals or not 10 <= self.intervals <= 2000:
            raise ChainOCPError(f"intervals={self.intervals!r} must be an integer in [10, 2000]")
        checks = [("t_f", 1.0, 5000.0), ("EA_N", 1.0, 1e7), ("alpha_s", 0.0, 10.0), ("tension_floor_N", 0.0, 10.0),
                  ("thrust_max_N", 1e-4, 100.0), ("deploy_reg", 0.0, 100.0), ("fine_time_s", 0.0, 5000.0),
                  ("m_B", 1e-3, 1e4), ("mu", 0.0, 10.0), ("omega", 0.0, 1.0), ("deploy_accel_min", -100.0, 0.0),
                  ("deploy_accel_max", 0.0, 100.0)]
        for name, lo, hi in checks:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not lo <= v <= hi:
                raise ChainOCPError(f"{name}={v!r} must be a number in [{lo:g}, {hi:g}]")
        if not self.deploy_accel_min < self.deploy_accel_max:
            raise ChainOCPError("deploy_accel_min must be < deploy_accel_max")
        if self.tension_brake_N is not None and not (
                isinstance(self.tension_brake_N, (int, float)) and math.isfinite(self.tension_brake_N)
                and self.tension_floor_N < self.tension_brake_N <= 10.0):
            raise ChainOCPError(f"tension_brake_N={self.tension_brake_N!r} must be None or in (tension_floor_N, 10]")
        if not (math.isfinite(self.brake_length_m) and self.brake_length_m > 0):
            raise ChainOCPError(f"brake_length_m={self.brake_length_m!r} must be > 0")
        if self.transcription not in ("radau", "trapezoid"):
            raise ChainOCPError(f"transcription={self.transcription!r} must be 'radau' or 'trapezoid'")
        if self.mu <= 0:
            raise ChainOCPError(f"mu={self.mu} must be > 0 (the chain needs line mass)")
        object.__setattr__(self, "beads", int(self.beads))
        object.__setattr__(self, "intervals", int(self.intervals))


def from_scenario(**changes) -> ChainConfig:
    """ChainConfig with the scenario's physical parameters (tsr_plant.model.Params) and deploy limits."""
    from tsr_plant import scenario
    from tsr_plant.model import Params
    p = Params()
    base = dict(m_B=p.m_B, mu=p.mu, omega=p.omega, deploy_accel_min=scenario.PLANT_LIMITS.deploy_accel_min,
                deploy_accel_max=scenario.PLANT_LIMITS.deploy_accel_max)
    base.update(changes)
    return ChainConfig(**base)


def state_size(k: int) -> int:
    return 4 * k + 6  # r_1..r_K, u_1..u_K, r_C, u_C, l0, l0_dot


def _unpack(x, k):
    rb = [x[2 * j:2 * j + 2] for j in range(k)]
    ub = [x[2 * k + 2 * j:2 * k + 2 * j + 2] for j in range(k)]
    o = 4 * k
    return rb, ub, x[o:o + 2], x[o + 2:o + 4], x[o + 4], x[o + 5]


def _drift(r, v, w):
    return ca.vertcat(2 * w * v[1], -2 * w * v[0] + 3 * w**2 * r[1])


def dynamics_function(cfg: ChainConfig) -> ca.Function:
    """(x, u = [F_x, F_z, l0_ddot]) -> (x', T (K + 1 segment tensions, P outward))."""
    k, w, mu, ea, al = cfg.beads, cfg.omega, cfg.mu, cfg.EA_N, cfg.alpha_s
    x, u = ca.SX.sym("x", state_size(k)), ca.SX.sym("u", 3)
    rb, ub, r_c, u_c, l0, ld = _unpack(x, k)
    n = k + 1
    seg_l = l0 / n
    nodes = [ca.SX.zeros(2)] + rb + [r_c]
    d0 = nodes[1] - nodes[0]
    mat = [ld * d0 / ca.norm_2(d0)] + ub + [u_c]  # material velocity at every node (P: the exit velocity)
    s = [j / n for j in range(n + 1)]
    # node velocities (beads slide along the material)
    vel = [ca.SX.zeros(2)]
    for j in range(1, n):
        vel.append(ub[j - 1] - (1 - s[j]) * ld * (nodes[j + 1] - nodes[j - 1]) / (2 * seg_l))
    vel.append(u_c)
    tens, taus = [], []
    for i in range(n):
        dv = nodes[i + 1] - nodes[i]
        ell = ca.norm_2(dv)
        tau = dv / ell
        eps = ell / seg_l - 1
        eps_dot = ca.dot(tau, vel[i + 1] - vel[i]) / seg_l - ell * (ld / n) / seg_l**2
        tens.append(ea * (eps + al * eps_dot))
        taus.append(tau)
    m_seg = mu * seg_l
    rd, ud = [], []
    for j in range(1, n):
        a = (tens[j] * taus[j] - tens[j - 1] * taus[j - 1]) / m_seg + _drift(nodes[j], mat[j], w)
        a = a + (1 - s[j]) * ld * (mat[j - 1] - mat[j + 1]) / (2 * seg_l)
        rd.append(vel[j])
        ud.append(a)
    m_c = cfg.m_B + m_seg / 2
    acc_c = (u[:2] - tens[-1] * taus[-1] + (mu * ld / (2 * n)) * (mat[k] - u_c) / 2) / m_c + _drift(r_c, u_c, w)
    xd = ca.vertcat(*rd, *ud, u_c, acc_c, ld, u[2])
    return ca.Function(f"chain_{k}", [x, u], [xd, ca.vertcat(*tens)])


def grid(cfg: ChainConfig) -> np.ndarray:
    n_fine = max(2, cfg.intervals // 3)
    t_fine = min(cfg.fine_time_s, 0.4 * cfg.t_f)
    if t_fine <= 0:
        return np.linspace(0.0, cfg.t_f, cfg.intervals + 1)
    fine = np.linspace(0.0, 1.0, n_fine + 1) ** 1.5 * t_fine
    return np.concatenate([fine, np.linspace(t_fine, cfg.t_f, cfg.intervals - n_fine + 1)[1:]])


def initial_state(cfg: ChainConfig, r0, v0, l0: float, l0_dot: float) -> np.ndarray:
    """A straight line P-C at rest strain (as the truth plant starts): beads on the chord at s_j |PC|, the
    material velocity of the line the rigid motion of the chord at the bead (radial pay-out + rotation)."""
    r0, v0 = np.asarray(r0, float), np.asarray(v0, float)
    k = cfg.beads
    n = k + 1
    rn = float(np.hypot(*r0))
    e = r0 / rn
    rb = [j / n * r0 for j in range(1, n)]
    v_tan = v0 - float(v0 @ e) * e
    ub = [l0_dot * e + j / n * v_tan for j in range(1, n)]
    return np.concatenate([np.ravel(rb), np.ravel(ub), r0, v0, [l0, l0_dot]])


def _guess(cfg: ChainConfig, tg, x0, r_f):
    """C on a cubic Hermite path r0, v0 -> r_f, 0; l0 the running max of |r_C| (l0' >= 0); beads on the chord."""
    k = cfg.beads
    n = k + 1
    o = 4 * k
    r0, v0 = x0[o:o + 2], x0[o + 2:o + 4]
    T = cfg.t_f
    s = tg / T
    h00, h10, h01 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2
    rc = np.outer(h00, r0) + np.outer(h10 * T, v0) + np.outer(h01, r_f)
    d00, d10, d01 = (6 * s**2 - 6 * s) / T, 3 * s**2 - 4 * s + 1, (-6 * s**2 + 6 * s) / T
    vc = np.outer(d00, r0) + np.outer(d10, v0) + np.outer(d01, r_f)
    rn = np.hypot(rc[:, 0], rc[:, 1])
    l0 = np.maximum.accumulate(rn) * (1 + cfg.tension_floor_N / cfg.EA_N) ** -1
    l0 = np.maximum(l0, x0[o + 4])
    ld = np.gradient(l0, tg)
    ld[0] = x0[o + 5]
    ld = np.maximum(ld, 0.0)
    X = np.zeros((state_size(k), tg.size))
    e = rc / rn[:, None]
    for j in range(1, n):
        X[2 * (j - 1):2 * j] = (j / n * rc).T
        X[2 * k + 2 * (j - 1):2 * k + 2 * j] = (ld[:, None] * e + j / n * (vc - np.sum(vc * e, 1)[:, None] * e)).T
    X[o:o + 2], X[o + 2:o + 4], X[o + 4], X[o + 5] = rc.T, vc.T, l0, ld
    X[:, 0] = x0
    acc = np.gradient(vc, tg, axis=0)
    F = np.clip(cfg.m_B * acc.T, -cfg.thrust_max_N / 2, cfg.thrust_max_N / 2)
    return X, F, np.gradient(ld, tg)


def solve(cfg: ChainConfig, x0, r_f, initial=None, mu_init: float | None = None) -> dict:
    """The chain plan; x0 from initial_state(). Returns t, x (n_x, M), u (3, M), xdot, tension (K+1, M) at every
    point where the transcription evaluates the dynamics (trapezoid: the grid; radau: the grid and the stage
    points t_k + h/3; the controls are linear between grid points in both), grid_t, cost, energy, status, ok,
    solve_s (CPU), iterations, config."""
    k = cfg.beads
    f = dynamics_function(cfg)
    tg = grid(cfg)
    n = tg.size - 1
    nx = state_size(k)
    o = 4 * k
    opti = ca.Opti()
    X = opti.variable(nx, n + 1)
    h = ca.DM(np.diff(tg)).T
    hx = ca.repmat(h, nx, 1)
    if cfg.transcription == "trapezoid":
        U = opti.variable(3, n + 1)
        xd, tens = f.map(n + 1)(X, U)
        opti.subject_to(X[:, 1:] == X[:, :-1] + hx / 2 * (xd[:, :-1] + xd[:, 1:]))
        f2 = ca.sum1(U[:2, :] ** 2)
        energy = ca.sum2(h / 4 * (f2[:-1] + f2[1:]))
        reg = cfg.deploy_reg * ca.sum2(h / 2 * (U[2, :-1] ** 2 + U[2, 1:] ** 2))
        XA, UA, XDA, TA, t_all = X, U, xd, tens, tg
        path = [(X, tens[:, 1:])]
    else:  # Radau IIA, 2 stages (c = 1/3, 1): L-stable, the unresolved axial modes decay instead of ringing
        # controls piecewise linear between the grid points (continuous, as the trapezoid's and the playback's)
        XC = opti.variable(nx, n)
        U = opti.variable(3, n + 1)
        U1, U2 = (2 * U[:, :-1] + U[:, 1:]) / 3, U[:, 1:]
        k1, t1 = f.map(n)(XC, U1)
        k2, t2 = f.map(n)(X[:, 1:], U2)
        opti.subject_to(XC == X[:, :-1] + hx * (5 / 12 * k1 - 1 / 12 * k2))
        opti.subject_to(X[:, 1:] == X[:, :-1] + hx * (3 / 4 * k1 + 1 / 4 * k2))
        e1, e2 = ca.sum1(U1[:2, :] ** 2), ca.sum1(U2[:2, :] ** 2)
        energy = ca.sum2(h / 2 * (3 / 4 * e1 + 1 / 4 * e2))
        reg = cfg.deploy_reg * ca.sum2(h * (3 / 4 * U1[2, :] ** 2 + 1 / 4 * U2[2, :] ** 2))
        xd0, t0_ = f(X[:, 0], U[:, 0])
        # dense order: t0, then per interval (stage, end)
        XA = ca.horzcat(X[:, 0], ca.reshape(ca.vertcat(XC, X[:, 1:]), nx, 2 * n))
        UA = ca.horzcat(U[:, 0], ca.reshape(ca.vertcat(U1, U2), 3, 2 * n))
        XDA = ca.horzcat(xd0, ca.reshape(ca.vertcat(k1, k2), nx, 2 * n))
        TA = ca.horzcat(t0_, ca.reshape(ca.vertcat(t1, t2), k + 1, 2 * n))
        t_all = np.concatenate([[tg[0]], np.ravel(np.column_stack([tg[:-1] + np.diff(tg) / 3, tg[1:]]))])
        path = [(XC, t1), (X[:, 1:], t2)]
    for xs, ts in path:
        opti.subject_to(ca.vec(ts) >= cfg.tension_floor_N)
        opti.subject_to(xs[o + 5, :] >= 0)
        if cfg.tension_brake_N is not None:
            cap = cfg.tension_floor_N + (cfg.tension_brake_N - cfg.tension_floor_N) / (
                1 + (xs[o + 4, :] / cfg.brake_length_m) ** 4)
            opti.subject_to(ca.vec(ts - ca.repmat(cap, cfg.beads + 1, 1)) <= 0)
    # controls linear between grid points: their bounds (convex) at the grid points hold in between
    opti.subject_to(opti.bounded(cfg.deploy_accel_min, U[2, :], cfg.deploy_accel_max))
    opti.subject_to(ca.sum1(U[:2, :] ** 2) <= cfg.thrust_max_N**2)
    opti.subject_to(X[:, 0] == x0)
    opti.subject_to(X[o:o + 2, n] == np.asarray(r_f, float))
    opti.subject_to(X[o + 2:o + 4, n] == 0)
    opti.minimize(energy + reg)
    guess = initial or (lambda tt: _guess(cfg, tt, np.asarray(x0, float), np.asarray(r_f, float)))
    xg, fg, ag = guess(tg)
    ug = np.vstack([fg, np.clip(ag, cfg.deploy_accel_min, cfg.deploy_accel_max)])
    opti.set_initial(X, xg)
    opti.set_initial(U, ug)
    if cfg.transcription == "radau":
        opti.set_initial(XC, (2 * xg[:, :-1] + xg[:, 1:]) / 3)
        opti.set_initial(U, ug)
    ipopt = {"max_iter": cfg.max_iter, "print_level": 0, "sb": "yes", "tol": 1e-8, "acceptable_tol": 1e-6}
    if mu_init is not None:  # a warm start near the solution: start the barrier small
        ipopt["mu_init"] = mu_init
    opti.solver("ipopt", {"print_time": False}, ipopt)
    c0 = time.process_time()
    try:
        sol = opti.solve()
        ok = True
    except RuntimeError:
        sol, ok = opti.debug, False
    cpu = time.process_time() - c0
    stats = opti.stats()
    return {"t": t_all, "x": np.array(sol.value(XA)), "u": np.array(sol.value(UA)), "xdot": np.array(sol.value(XDA)),
            "tension": np.array(sol.value(TA)), "grid_t": tg, "energy": float(sol.value(energy)),
            "cost": float(sol.value(energy + reg)), "status": stats.get("return_status", "?"), "ok": ok,
            "solve_s": cpu, "iterations": int(stats.get("iter_count", -1)), "config": dataclasses.asdict(cfg)}


def plan_from_scenario(cfg: ChainConfig, deviation: bool = False) -> dict:
    """solve() from the scenario's start (nominal unless deviation) to the capture point."""
    from tsr_plant import scenario
    l, l_dot, th, th_dot, _, _ = scenario.initial_state(deviation=deviation)
    e = np.array([math.cos(th), -math.sin(th)])
    e_th = np.array([-math.sin(th), -math.cos(th)])
    r0, v0 = l * e, l_dot * e + l * th_dot * e_th
    x0 = initial_state(cfg, r0, v0, l, l_dot)
    return solve_continued(cfg, x0, scenario.CAPTURE_POINT_XZ_M)


def solve_continued(cfg: ChainConfig, x0, r_f, coarse_intervals: int = 40) -> dict:
    """solve() on a grid finer than coarse_intervals warm-started from the coarse solution (mesh continuation:
    IPOPT from the Hermite guess stalls on 200 Radau intervals, measured); solve_s and iterations are the sums."""
    if cfg.intervals <= coarse_intervals:
        return solve(cfg, x0, r_f)
    coarse = solve(dataclasses.replace(cfg, intervals=coarse_intervals), x0, r_f)
    if not coarse["ok"]:
        return solve(cfg, x0, r_f)
    plan = ChainPlan(coarse)

    def initial(tg):
        return (np.array([plan.state(t) for t in tg]).T, np.array([plan.control(t)[:2] for t in tg]).T,
                np.array([plan.control(t)[2] for t in tg]))
    fine = solve(cfg, x0, r_f, initial=initial, mu_init=1e-4)
    fine["solve_s"] += coarse["solve_s"]
    fine["iterations_coarse"] = coarse["iterations"]
    fine["iterations"] += coarse["iterations"]
    return fine


# --------------------------------------------------------------------------------------------- the plan as data
class ChainPlan:
    """Interpolation of a solved chain plan: controls linear between the evaluation points, states cubic Hermite."""

    def __init__(self, sol: dict):
        self.sol = sol
        self.t, self.x, self.u, self.xd, self.tens = sol["t"], sol["x"], sol["u"], sol["xdot"], sol["tension"]
        self.k = int(sol["config"]["beads"])
        self.t_f = float(self.t[-1])

    def _seg(self, t):
        tt = self.t
        i = int(np.clip(np.searchsorted(tt, t, side="right") - 1, 0, tt.size - 2))
        h = tt[i + 1] - tt[i]
        return i, h, min(max((t - tt[i]) / h, 0.0), 1.0)

    def state(self, t: float) -> np.ndarray:
        """Cubic Hermite through the states and rates at the evaluation points."""
        i, h, s = self._seg(t)
        h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
        return h00 * self.x[:, i] + h10 * h * self.xd[:, i] + h01 * self.x[:, i + 1] + h11 * h * self.xd[:, i + 1]

    def control(self, t: float) -> np.ndarray:
        i, _, s = self._seg(t)
        return (1 - s) * self.u[:, i] + s * self.u[:, i + 1]

    def tension(self, t: float) -> np.ndarray:
        i, _, s = self._seg(t)
        return (1 - s) * self.tens[:, i] + s * self.tens[:, i + 1]

    def point_C(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        x = self.state(t)
        o = 4 * self.k
        return x[o:o + 2], x[o + 2:o + 4]

    def line_direction_C(self, t: float) -> np.ndarray:
        """Unit vector of the last segment (last bead -> C) at t."""
        x = self.state(t)
        o = 4 * self.k
        d = x[o:o + 2] - x[2 * (self.k - 1):2 * self.k]
        return d / np.linalg.norm(d)


def reintegrate(sol: dict, rtol: float = 1e-9, atol: float = 1e-9) -> dict:
    """Re-integrate the plan's controls (linear between the evaluation points) on the chain model with an adaptive
    implicit integrator (scipy Radau, exact Jacobian) from the plan's start; the state at the evaluation points."""
    from scipy.integrate import solve_ivp
    cfg = ChainConfig(**sol["config"])
    f = dynamics_function(cfg)
    plan = ChainPlan(sol)
    tg = sol["t"]

    xs, us = ca.SX.sym("x", f.size1_in(0)), ca.SX.sym("u", 3)
    jac = ca.Function("chain_jacobian", [xs, us], [ca.jacobian(f(xs, us)[0], xs)])

    def rhs(t, x):
        return np.array(f(x, plan.control(t))[0]).ravel()

    def jf(t, x):
        return np.array(jac(x, plan.control(t)))

    r = solve_ivp(rhs, (tg[0], tg[-1]), sol["x"][:, 0], method="Radau", t_eval=tg, rtol=rtol, atol=atol, jac=jf)
    tens = np.array([np.array(f(r.y[:, i], plan.control(tg[i]))[1]).ravel() for i in range(tg.size)]).T
    return {"t": r.t, "x": r.y, "tension": tens, "success": bool(r.success), "message": r.message}


def save_npz(path: str, sol: dict) -> None:
    """The chain plan as .npz: at the M evaluation points (solve()): t (M,), x (4K+6, M) [r_1..r_K, u_1..u_K, r_C, v_C, l0, l0_dot], u (3, M)
    [F_x, F_z world N, l0_ddot], xdot, tension (K+1, M) [N, P outward], grid_t (the collocation grid),
    info_json (config, cost, status)."""
    info = {k: sol[k] for k in ("energy", "cost", "status", "ok", "solve_s", "iterations")}
    info["config"] = sol["config"]
    info["state_layout"] = "r_1..r_K (x,z), u_1..u_K (material velocity), r_C, v_C, l0, l0_dot"
    info["control_layout"] = "F_x, F_z (world, N), l0_ddot (m/s^2)"
    with open(path, "wb") as fh:  # the exact path (np.savez would append .npz)
        np.savez(fh, t=sol["t"], grid_t=sol["grid_t"], x=sol["x"], u=sol["u"], xdot=sol["xdot"], tension=sol["tension"],
                 info_json=np.array(json.dumps(info)))


def summary(sol: dict) -> dict:
    k = int(sol["config"]["beads"])
    o = 4 * k
    x = sol["x"]
    return {"model": "chain", "beads": k, "tension_brake_N": sol["config"].get("tension_brake_N"),
            "EA_N": sol["config"]["EA_N"], "transcription": sol["config"]["transcription"], "status": sol["status"], "ok": sol["ok"], "energy_N2s": sol["energy"],
            "cost": sol["cost"], "tf": float(sol["t"][-1]), "solve_time_s": sol["solve_s"],
            "iterations": sol["iterations"], "intervals": int(sol["grid_t"].size - 1),
            "tension_min_N": float(np.min(sol["tension"][:, 1:])), "tension_max_N": float(np.max(sol["tension"])),
            "l0_dot_min_mps": float(np.min(x[o + 5])), "l0_final_m": float(x[o + 4, -1]),
            "thrust_max_N": float(np.max(np.hypot(sol["u"][0], sol["u"][1]))),
            "thrust_impulse_Ns": float(np.trapezoid(np.hypot(sol["u"][0], sol["u"][1]), sol["t"]))}
