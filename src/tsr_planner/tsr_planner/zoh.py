"""Zero-order-hold transcription of the approach OCP: the controls are what the controller applies.

The controller holds each command over one control period (CONTROL_PERIOD_S = 0.1 s, tsr_controller's
control_period_s default) from the ticks t_k = k * period. Here the plan's controls are exactly that: one value u_k
per period, held; the state is carried across the period by `substeps` RK4 steps of the plan's own model
(tsr_plant.model.rk4_step), i.e. direct multiple shooting on the controller's grid. A period shorter than the
rest closes tf when tf is not a multiple of the period.

Decision vector (scaled, stage-major; the order fatrop's structure detection needs, see docs/planner.md):
    z = [x~_0, v~_0, x~_1, v~_1, ..., x~_{N-1}, v~_{N-1}, x~_N]
with x = STATE_SCALE x~ and the stage controls v~:
    energy: v = u = [l_ddot0, F_Bx, F_Bz, F_M]                         (4 values, bounds = the applied bounds)
    fuel:   v = [l_ddot0, F+_Bx, F+_Bz, F+_M, F-_Bx, F-_Bz, F-_M], F = F+ - F-, 0 <= F+- <= thrust_max, so
            |F| <= thrust_max holds for the applied F and sum (F+ + F-) dt is the exact L1 fuel at the optimum
            (one of F+, F- is zero there whenever the fuel weight is positive): an LP-like stage cost, no smoothing.
Constraints, one block of 6 per stage k, in stage order: g_k = x~_{k+1} - Phi(x~_k, u_k, dt_k) = 0.
Objective / cost_scale: sum_k dt_k [1/2 |F_k|^2 (energy) or sum |F_k| (fuel) + eps (l_ddot0_k - ref)^2], exact for a
held control. Parameters: [model p (6), eps, ref, 1/cost_scale, dt_0 .. dt_{N-1}]: one NLP per (N, model,
substeps, cost), every tf with the same number of periods reuses it. Bounds on the state (phi, l) hold at the
ticks t_k, where the controller and accuracy.resimulate look.
"""
from __future__ import annotations

import functools
import math
import time

import casadi as ca
import numpy as np

from tsr_plant import model as tsr_model

from . import codegen
from . import models as planner_models
from .problem import CONTROL_PERIOD_S
from .transcription import INPUT_SCALE, STATE_SCALE, _assembly, _coo_sparsity

N_X = 6
N_PAR_FIXED = 9  # model p (6), eps, ref, 1/cost_scale; then the N period lengths


def period_grid(tf: float, period: float = CONTROL_PERIOD_S) -> np.ndarray:
    """Period lengths dt_k covering [0, tf] from t = 0 in steps of `period`: the last one may be shorter, or longer
    by less than 1e-6 periods (no near-empty last stage)."""
    n = max(1, int(math.ceil(tf / period - 1e-6)))
    dts = np.full(n, float(period))
    dts[-1] = tf - (n - 1) * period
    return dts


def n_controls(cost: str) -> int:
    return 4 if cost == "energy" else 7


def applied_controls(v: np.ndarray, cost: str) -> np.ndarray:
    """Physical stage controls (n, 4 or 7) -> the applied u (n, 4)."""
    v = np.atleast_2d(v)
    return v if cost == "energy" else np.column_stack([v[:, 0], v[:, 1:4] - v[:, 4:7]])


def split_controls(u: np.ndarray, cost: str) -> np.ndarray:
    """Applied u (n, 4) -> the stage controls of `cost` (F+ = max(F, 0), F- = max(-F, 0) for fuel)."""
    u = np.atleast_2d(u)
    return u if cost == "energy" else np.column_stack([u[:, 0], np.maximum(u[:, 1:], 0), np.maximum(-u[:, 1:], 0)])


@functools.lru_cache(maxsize=None)
def stage_functions(variant: str, substeps: int, cost: str) -> dict:
    """Per-stage SX functions of scaled w = (x~, v~) with the period length dt: the state after the period Phi, the
    stage cost q, and their first and second derivatives (Hessian upper triangle), with their sparsity."""
    nv = n_controls(cost)
    xs, vs, dt, p = ca.SX.sym("xs", N_X), ca.SX.sym("vs", nv), ca.SX.sym("dt"), ca.SX.sym("p", 6)
    eps, ref, lam, a = ca.SX.sym("eps"), ca.SX.sym("ref"), ca.SX.sym("lam", N_X), ca.SX.sym("a")
    w = ca.vertcat(xs, vs)
    v = vs * ca.DM(_control_scale(cost))
    u = v if cost == "energy" else ca.vertcat(v[0], v[1:4] - v[4:7])
    if planner_models.is_tsr(variant):
        step = tsr_model.rk4_step(variant, int(substeps))
    else:
        step = _rk4(planner_models.dynamics(variant), int(substeps))
    phi = step(xs * ca.DM(STATE_SCALE), u, p, dt) / ca.DM(STATE_SCALE)
    thrust_cost = 0.5 * ca.sumsqr(u[1:]) if cost == "energy" else ca.sum1(v[1:])
    q = dt * (thrust_cost + eps * (u[0] - ref) ** 2)
    jphi = ca.densify(ca.jacobian(phi, w))  # 6 x nw
    gq = ca.gradient(q, vs)
    hess = ca.triu(ca.hessian(a * q + ca.dot(lam, phi), w)[0])
    return {"shoot": ca.Function("zoh_shoot", [xs, vs, dt, p], [phi]),
            "first": ca.Function("zoh_first", [xs, vs, dt, p], [phi, jphi.nz[:]]),
            "cost": ca.Function("zoh_cost", [vs, dt, eps, ref], [q, gq]),
            "second": ca.Function("zoh_second", [xs, vs, dt, p, lam, a, eps, ref], [hess.nz[:]]),
            "jac_sparsity": jphi.sparsity(), "hess_sparsity": hess.sparsity()}


def _control_scale(cost: str) -> np.ndarray:
    return INPUT_SCALE if cost == "energy" else np.concatenate([INPUT_SCALE, INPUT_SCALE[1:]])


@functools.lru_cache(maxsize=None)
def _rk4(f: ca.Function, substeps: int) -> ca.Function:
    """RK4 step (x, u, p, dt) of a registered (non-tsr_plant) model."""
    x, u, p, dt = ca.SX.sym("x", 6), ca.SX.sym("u", 4), ca.SX.sym("p", 6), ca.SX.sym("dt")
    h, xk = dt / substeps, x
    for _ in range(substeps):
        k1 = f(xk, u, p)
        k2 = f(xk + h / 2 * k1, u, p)
        k3 = f(xk + h / 2 * k2, u, p)
        k4 = f(xk + h * k3, u, p)
        xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("rk4", [x, u, p, dt], [xk])


class ZohTranscription:
    """The ZOH multiple-shooting NLP of N periods; solvers are created on first use and kept."""

    def __init__(self, n_periods: int, variant: str, substeps: int, cost: str, solver_key: tuple,
                 compiled: bool = False, fine_periods: int = 0, fine_substeps: int = 8):
        t0 = time.perf_counter()
        self.n, self.variant, self.substeps, self.cost = int(n_periods), variant, int(substeps), cost
        self.solver_key = solver_key
        self.nv = n_controls(cost)
        self.nw = N_X + self.nv
        n, nw = self.n, self.nw
        self.n_vars = nw * n + N_X
        self.n_con = N_X * n
        z = ca.MX.sym("z", self.n_vars)
        par = ca.MX.sym("par", N_PAR_FIXED + n)
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", self.n_con)
        W = ca.reshape(z[:nw * n], nw, n)
        XS, VS = W[:N_X, :], W[N_X:, :]
        x_next = ca.horzcat(XS[:, 1:], z[nw * n:])
        dts, p_model, eps, ref, inv_cs = par[N_PAR_FIXED:].T, par[:6], par[6], par[7], par[8]
        lam = -ca.reshape(lam_g, N_X, n)
        # stage groups: the first fine_periods periods (short tether: fast dynamics) with fine_substeps RK4 steps
        n_fine = min(max(int(fine_periods), 0), n)
        groups = [(0, n_fine, max(int(fine_substeps), self.substeps)), (n_fine, n, self.substeps)]
        groups = [grp for grp in groups if grp[1] > grp[0]]
        self.groups = groups
        shoots, phis, jphis, h_vals = [], [], [], []
        rows, cols, h_rows, h_cols = [], [], [], []
        for a, b, m in groups:
            fns = stage_functions(variant, m, cost)
            if compiled and m == self.substeps:  # (the few fine stages stay interpreted: compiling them is slow)
                fns = {**fns, **{k: codegen.compiled(fns[k]) for k in ("shoot", "first", "second")}}
            sl = slice(a, b)
            shoots.append(fns["shoot"].map(b - a)(XS[:, sl], VS[:, sl], dts[:, sl], p_model))
            phi_g, jphi_g = fns["first"].map(b - a)(XS[:, sl], VS[:, sl], dts[:, sl], p_model)
            phis.append(phi_g)
            jphis.append(ca.vec(jphi_g))
            h_vals.append(ca.vec(fns["second"].map(b - a)(XS[:, sl], VS[:, sl], dts[:, sl], p_model, lam[:, sl],
                                                          lam_f * inv_cs, eps, ref)))
            # constraint Jacobian: -(the dense 6 x nw stage block) at (6k, nw k)
            jr, jc = (np.array(v) for v in fns["jac_sparsity"].get_triplet())
            stage = np.repeat(np.arange(a, b), jr.size)
            rows.append(N_X * stage + np.tile(jr, b - a))
            cols.append(nw * stage + np.tile(jc, b - a))
            # Lagrangian Hessian: stage blocks (upper triangle) of a q - lam^T Phi (the x_{k+1} part of g is linear)
            hr, hc = (np.array(v) for v in fns["hess_sparsity"].get_triplet())
            stage_h = np.repeat(np.arange(a, b), hr.size)
            h_rows.append(nw * stage_h + np.tile(hr, b - a))
            h_cols.append(nw * stage_h + np.tile(hc, b - a))
        g = ca.vec(x_next - ca.horzcat(*shoots))
        g_jac = ca.vec(x_next - ca.horzcat(*phis))
        q, gq = stage_functions(variant, self.substeps, cost)["cost"].map(n)(VS, dts, eps, ref)
        obj = ca.sum2(q) * inv_cs
        grad = ca.vertcat(ca.vec(ca.vertcat(ca.DM.zeros(N_X, n), gq)), ca.DM.zeros(N_X, 1)) * inv_cs
        # ... and I at the columns of x_{k+1}
        n_var = sum(r.size for r in rows)
        rows = np.concatenate(rows + [np.arange(N_X * n)])
        cols = np.concatenate(cols + [nw * np.repeat(np.arange(1, n + 1), N_X) + np.tile(np.arange(N_X), n)])
        jac_sp, jac_inv, jac_nnz = _coo_sparsity(self.n_con, self.n_vars, rows, cols)
        const_nz = np.zeros(jac_nnz)
        const_nz[jac_inv[n_var:]] = 1.0
        a_jac = _assembly(jac_nnz, jac_inv[:n_var], np.arange(n_var), n_var)
        jac = ca.MX(jac_sp, ca.DM(const_nz) - ca.mtimes(a_jac, ca.vertcat(*jphis)))
        h_rows, h_cols = np.concatenate(h_rows), np.concatenate(h_cols)
        hess_sp, hess_inv, hess_nnz = _coo_sparsity(self.n_vars, self.n_vars, h_rows, h_cols)
        a_hess = _assembly(hess_nnz, hess_inv, np.arange(h_rows.size), h_rows.size)
        hess = ca.MX(hess_sp, ca.mtimes(a_hess, ca.vertcat(*h_vals)))
        self.nlp = {"x": z, "p": par, "f": obj, "g": g}
        self.fn_grad_f = ca.Function("zoh_grad_f", [z, par], [obj, grad], ["x", "p"], ["f", "grad"])
        self.fn_jac_g = ca.Function("zoh_jac_g", [z, par], [g_jac, jac], ["x", "p"], ["g", "jac"])
        self.fn_hess_l = ca.Function("zoh_hess_l", [z, par, lam_f, lam_g], [hess], ["x", "p", "lam_f", "lam_g"],
                                     ["hess"])
        v_phys = VS * ca.DM(_control_scale(cost))
        thrust = v_phys[1:4, :] if cost == "energy" else v_phys[1:4, :] - v_phys[4:7, :]
        energy = ca.mtimes(0.5 * ca.sum1(thrust**2), dts.T)
        reg = ca.mtimes((v_phys[0, :] - ref) ** 2, dts.T)
        fuel = ca.mtimes(ca.sum1(ca.fabs(thrust)), dts.T)
        self.cost_terms = ca.Function("zoh_cost_terms", [z, par], [energy, reg, fuel])
        # step doubling: |x_{k+1} - Phi_2M(x_k, u_k)| estimates the integration error of the M-step RK4 [SI]
        fine = ca.horzcat(*[stage_functions(variant, 2 * m, cost)["shoot"].map(b - a)(
            XS[:, a:b], VS[:, a:b], dts[:, a:b], p_model) for a, b, m in groups])
        self.integration_error = ca.Function("zoh_integration_error", [z, par],
                                             [ca.fabs(x_next - fine).T * ca.repmat(ca.DM(STATE_SCALE).T, n, 1)])
        self._solvers = {}
        self.build_time_s = time.perf_counter() - t0

    def solver(self, kind: str = "ipopt", warm: bool = False, tol: float | None = None, push: float = 1e-5,
               max_iter: int | None = None):
        key = (kind, warm, tol, push if warm else None, max_iter)
        if key not in self._solvers:
            key_tol, key_max_iter, _ = self.solver_key  # no wall-time limit: iterations bound a ZOH solve, so
            # the machine's load never decides the result
            tol = key_tol if tol is None else tol
            max_iter = key_max_iter if max_iter is None else max_iter
            t0 = time.perf_counter()
            if kind == "ipopt":
                opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": tol,
                        "ipopt.acceptable_tol": max(1e-6, 100 * tol), "ipopt.acceptable_iter": 10,
                        "ipopt.max_iter": max_iter,
                        "ipopt.mu_strategy": "adaptive", "ipopt.linear_solver": "mumps",
                        "ipopt.mumps_pivot_order": 0, "ipopt.mumps_scaling": 0,
                        "ipopt.constr_viol_tol": 1e-8, "error_on_fail": False, "calc_lam_p": False}
                if warm:
                    opts.update({"ipopt.warm_start_init_point": "yes", "ipopt.warm_start_bound_push": push,
                                 "ipopt.warm_start_slack_bound_push": push, "ipopt.warm_start_mult_bound_push": push,
                                 "ipopt.mu_init": 1e-5})
            else:
                raise ValueError(f"unknown solver {kind!r}")
            opts.update({"no_nlp_grad": True, "grad_f": self.fn_grad_f, "jac_g": self.fn_jac_g,
                         "hess_lag": self.fn_hess_l})
            self._solvers[key] = ca.nlpsol(f"zoh_{kind}", kind, self.nlp, opts)
            self.build_time_s += time.perf_counter() - t0
        return self._solvers[key]

    # --- packing
    def pack(self, X: np.ndarray, V: np.ndarray) -> np.ndarray:
        """X (N+1, 6), V (N, nv) physical -> z."""
        W = np.hstack([X[:self.n] / STATE_SCALE, V / _control_scale(self.cost)]).reshape(-1)
        return np.concatenate([W, X[self.n] / STATE_SCALE])

    def unpack(self, z) -> tuple[np.ndarray, np.ndarray]:
        z = np.asarray(z, dtype=float).reshape(-1)
        W = z[:self.nw * self.n].reshape(self.n, self.nw)
        X = np.vstack([W[:, :N_X], z[self.nw * self.n:]]) * STATE_SCALE
        return X, W[:, N_X:] * _control_scale(self.cost)

    def bounds(self, x_lower, x_upper, u_lower, u_upper, x0, xf):
        n = self.n
        xl, xu = np.tile(x_lower, (n + 1, 1)), np.tile(x_upper, (n + 1, 1))
        xl[0] = xu[0] = x0
        xl[-1] = xu[-1] = xf
        if self.cost == "energy":
            vl, vu = u_lower, u_upper
        else:  # F+- in [0, thrust_max]
            t = u_upper[1:]
            vl = np.concatenate([u_lower[:1], np.zeros(6)])
            vu = np.concatenate([u_upper[:1], t, -np.asarray(u_lower[1:])])
        return self.pack(xl, np.tile(vl, (n, 1))), self.pack(xu, np.tile(vu, (n, 1)))

    def parameters(self, p_model, eps, ref, cost_scale, dts) -> np.ndarray:
        return np.concatenate([p_model, [eps, ref, 1.0 / cost_scale], dts])
