"""LGR transcription of the approach OCP as a casadi/IPOPT NLP with structure-exploiting derivatives.

Decision vector (scaled, node-major):
    z = [x~_0, u~_0, x~_1, u~_1, ..., x~_{Nc-1}, u~_{Nc-1}, x~_Nc, (tf~)]
with x = STATE_SCALE * x~, u = INPUT_SCALE * u~, tf = TF_SCALE * tf~; x~_Nc is the final (non-collocated) point.
Constraints (scaled defects), one block of 6 per collocation point i of interval k:
    g_i = sum_j D_k[i, j] x~_j - c_i phi(x~_i, u~_i),   c_i = tf * fraction_k / 2,   phi = f(x, u; p) / STATE_SCALE
Objective: (sum_i c_i w_i q(u_i) + time_weight * tf) / cost_scale, q = 1/2 (F_Bx^2 + F_Bz^2 + F_M^2)
    + eps (l_ddot0 - ref)^2 (cost "energy") or sum_i sqrt(F_i^2 + delta^2) - delta + eps (...)^2 (cost "fuel",
    `running_cost`), with the LGR weights w_i.
Parameters: [model p (6), tf (fixed mode), time_weight, eps, ref, 1/cost_scale].
Optional tether-tension path constraint (`tension=True`): nc more rows after the defects,
    g_{6 nc + i} = T(x_i, u_i; p) / TENSION_SCALE   at every collocation point i,
with T the tension at C of `tsr_plant.model.tether_force(variant)`; its lower bound (min tension / TENSION_SCALE)
is a runtime bound (lbg), so only switching it on or off builds a different NLP.

Why not let casadi differentiate the whole NLP: with SX that costs ~1 s per 300-node mesh at construction (and every
refinement step creates a new mesh). Here the derivatives are per-node SX functions (built once per model variant),
mapped over the nodes, and assembled into the sparse Jacobian / Hessian by a constant assembly matrix, so building
an NLP costs only index bookkeeping. `reference_nlp` builds the plain SX NLP; the tests check both agree.
"""
from __future__ import annotations

import dataclasses
import functools
import time

import casadi as ca
import numpy as np

from tsr_plant import model as tsr_model

from . import lgr
from . import models as planner_models

N_X, N_U, N_W = 6, 4, 10
STATE_SCALE = np.array([1e3, 10.0, 1.0, 1e-2, 1e-2, 1e-2])
INPUT_SCALE = np.array([0.1, 0.1, 0.1, 0.1])
TF_SCALE = 100.0
TENSION_SCALE = 0.1  # N; tension rows are T / TENSION_SCALE (T ~ 0.01 ... 0.4 N on the chapter scenario)
N_PAR = 11  # model p (6), tf, time weight, eps, ref, 1/cost_scale


def running_cost(u, eps, ref, cost: tuple = ("energy",)):
    """Integrand q(u) of the objective, physical u. cost ("energy",): 1/2 (F_Bx^2 + F_Bz^2 + F_M^2), the chapter's;
    ("fuel", delta): sum_i sqrt(F_i^2 + delta^2) - delta, |F_i| smoothed over delta [N] (see docs/planner.md).
    Both + eps (l_ddot0 - ref)^2."""
    if cost[0] == "energy":
        q = 0.5 * ca.sumsqr(u[1:])
    elif cost[0] == "fuel":
        delta = float(cost[1])
        q = ca.sum1(ca.sqrt(u[1:] ** 2 + delta**2) - delta)
    else:
        raise ValueError(f"unknown cost {cost!r}")
    return q + eps * (u[0] - ref) ** 2


@functools.lru_cache(maxsize=None)
def node_functions(variant: str, cost: tuple = ("energy",)):
    """Per-node SX functions of scaled (x~, u~): values and first/second derivatives, with their sparsity."""
    f = planner_models.dynamics(variant)
    xs, us, p = ca.SX.sym("xs", N_X), ca.SX.sym("us", N_U), ca.SX.sym("p", 6)
    lam, a, eps, ref = ca.SX.sym("lam", N_X), ca.SX.sym("a"), ca.SX.sym("eps"), ca.SX.sym("ref")
    w = ca.vertcat(xs, us)
    x, u = xs * ca.DM(STATE_SCALE), us * ca.DM(INPUT_SCALE)
    phi = f(x, u, p) / ca.DM(STATE_SCALE)
    q = running_cost(u, eps, ref, cost)
    jphi = ca.jacobian(phi, w)
    gq = ca.gradient(q, w)
    lag = a * q - ca.dot(lam, phi)
    hess = ca.triu(ca.hessian(lag, w)[0])
    vt = a * gq - ca.mtimes(jphi.T, lam)  # d/dw of the Lagrangian term per unit c
    jsp, hsp = jphi.sparsity(), hess.sparsity()
    dyn = ca.Function("node_dyn", [xs, us, p], [phi])
    first = ca.Function("node_first", [xs, us, p], [phi, jphi.nz[:]])
    cost = ca.Function("node_cost", [us, eps, ref], [q, gq[N_X:]])
    second = ca.Function("node_second", [xs, us, p, lam, a, eps, ref], [hess.nz[:], vt])
    return dyn, first, cost, second, jsp, hsp


@functools.lru_cache(maxsize=None)
def tension_functions(variant: str):
    """Per-node SX functions of the scaled tension T~ = T(x, u; p) / TENSION_SCALE: value and gradient nonzeros,
    Hessian (upper triangle) nonzeros of nu * T~, with their sparsity in w = (x~, u~)."""
    tfn = tsr_model.tether_force(variant)
    xs, us, p, nu = ca.SX.sym("xs", N_X), ca.SX.sym("us", N_U), ca.SX.sym("p", 6), ca.SX.sym("nu")
    w = ca.vertcat(xs, us)
    t = tfn(xs * ca.DM(STATE_SCALE), us * ca.DM(INPUT_SCALE), p)[0] / TENSION_SCALE
    jt = ca.jacobian(t, w)  # 1 x 10
    ht = ca.triu(ca.hessian(nu * t, w)[0])
    value = ca.Function("node_tension", [xs, us, p], [t])
    first = ca.Function("node_tension_first", [xs, us, p], [t, jt.nz[:]])
    second = ca.Function("node_tension_second", [xs, us, p, nu], [ht.nz[:]])
    return value, first, second, jt.sparsity(), ht.sparsity()


def _coo_sparsity(nrow, ncol, rows, cols):
    """Unique (row, col) pairs in casadi's column-major nonzero order, and each entry's nonzero index."""
    rows, cols = np.asarray(rows, dtype=np.int64), np.asarray(cols, dtype=np.int64)
    keys = cols * nrow + rows
    uniq, inv = np.unique(keys, return_inverse=True)
    sp = ca.Sparsity.triplet(nrow, ncol, (uniq % nrow).tolist(), (uniq // nrow).tolist())
    return sp, inv, uniq.size


def _assembly(n_nz, nz_index, value_index, n_values):
    """Constant sparse matrix A (n_nz x n_values): nonzeros = A @ values (sums repeated entries)."""
    sp = ca.Sparsity.triplet(n_nz, n_values, np.asarray(nz_index).tolist(), np.asarray(value_index).tolist())
    return ca.DM(sp, 1.0)


@dataclasses.dataclass
class _Collocation:
    """Per collocation point of a mesh: interval fraction and LGR weight; the LGR differentiation matrices as
    triplets (point i, support node j, value)."""

    fraction: np.ndarray
    weight: np.ndarray
    d_i: np.ndarray
    d_j: np.ndarray
    d_v: np.ndarray

    @classmethod
    def of(cls, mesh) -> "_Collocation":
        nc = mesh.n_collocation
        frac, wts = np.empty(nc), np.empty(nc)
        d_i, d_j, d_v = [], [], []
        for k, deg in enumerate(mesh.degrees):
            o = mesh.offsets[k]
            frac[o:o + deg] = mesh.fractions[k]
            wts[o:o + deg] = lgr.weights(deg)
            dk = lgr.radau_differentiation(deg)
            ii, jj = np.nonzero(np.abs(dk) > 0)
            d_i.append(o + ii)
            d_j.append(o + jj)
            d_v.append(dk[ii, jj])
        return cls(frac, wts, np.concatenate(d_i), np.concatenate(d_j), np.concatenate(d_v))


@dataclasses.dataclass
class _Symbols:
    """Symbolic NLP inputs and the node-wise quantities every part of the NLP uses."""

    z: ca.MX  # decision vector
    par: ca.MX  # parameters
    lam_f: ca.MX  # objective multiplier
    lam_g: ca.MX  # constraint multipliers
    XS: ca.MX  # 6 x nc scaled states at the collocation points
    US: ca.MX  # 4 x nc scaled controls
    x_nodes: ca.MX  # 6 x (nc + 1) scaled states at all state nodes
    tf: ca.MX
    half_frac: ca.DM  # 1 x nc, fraction / 2
    c: ca.MX  # 1 x nc, c_i = tf * fraction / 2
    cw: ca.MX  # 1 x nc, c_i w_i (objective quadrature factor)


class Transcription:
    """The LGR NLP of one mesh, model variant and tf mode; IPOPT solvers are created on first use and kept."""

    def __init__(self, mesh, variant: str, free_tf: bool, solver_key: tuple, tension: bool = False,
                 cost: tuple = ("energy",)):
        t0 = time.perf_counter()
        self.mesh, self.variant, self.free_tf, self.solver_key = mesh, variant, free_tf, solver_key
        self.tension, self.cost = bool(tension), tuple(cost)
        self.f = planner_models.dynamics(variant)
        nc = mesh.n_collocation
        self.nc, self.n_nodes = nc, nc + 1
        self.n_vars = N_W * nc + N_X + (1 if free_tf else 0)
        self.n_defects = N_X * nc
        self.n_con = self.n_defects + (nc if self.tension else 0)
        col = _Collocation.of(mesh)
        self.interval_fraction, self.weights = col.fraction, col.weight
        s = self._symbols(col)
        g, g_jac, node = self._constraints(s, col)
        obj = (ca.mtimes(node["q"], s.cw.T) + s.par[7] * s.tf) * s.par[10]
        jac = self._constraint_jacobian(s, col, node)
        grad = self._objective_gradient(s, col, node)
        hess = self._lagrangian_hessian(s, col)
        self._define_functions(s, obj, g, g_jac, jac, grad, hess, node)
        self._solvers = {}
        self.build_time_s = time.perf_counter() - t0

    # --- construction steps
    def _symbols(self, col: _Collocation) -> _Symbols:
        nc = self.nc
        z = ca.MX.sym("z", self.n_vars)
        par = ca.MX.sym("par", N_PAR)
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", self.n_con)
        W = ca.reshape(z[:N_W * nc], N_W, nc)
        XS, US = W[:N_X, :], W[N_X:, :]
        x_nodes = ca.horzcat(XS, z[N_W * nc:N_W * nc + N_X])  # 6 x (nc + 1)
        tf = z[self.n_vars - 1] * TF_SCALE if self.free_tf else par[6]
        half_frac = ca.DM(0.5 * col.fraction).T  # 1 x nc
        c = tf * half_frac  # c_i = tf * fraction / 2
        cw = c * ca.DM(col.weight).T  # quadrature factor of the objective
        return _Symbols(z, par, lam_f, lam_g, XS, US, x_nodes, tf, half_frac, c, cw)

    def _constraints(self, s: _Symbols, col: _Collocation):
        """Constraint vector g (scaled defects, then tension rows), the same from the Jacobian's node functions
        (g_jac, shares their evaluation), and the node-wise values the derivatives reuse."""
        nc = self.nc
        dyn, first, cost, _, _, _ = node_functions(self.variant, self.cost)
        phi_only = dyn.map(nc)(s.XS, s.US, s.par[:6])  # for g
        phi, jphi = first.map(nc)(s.XS, s.US, s.par[:6])  # for the Jacobian
        q, gq = cost.map(nc)(s.US, s.par[8], s.par[9])
        node = {"phi": phi, "jphi": jphi, "q": q, "gq": gq}
        # defects: linear D part as a constant sparse matrix on the state nodes, nonlinear part per node
        d_mat = ca.DM(ca.Sparsity.triplet(self.n_nodes, nc, col.d_j.tolist(), col.d_i.tolist()), col.d_v)
        linear = ca.mtimes(s.x_nodes, d_mat)
        g = ca.vec(linear - phi_only * ca.repmat(s.c, N_X, 1))
        g_jac = ca.vec(linear - phi * ca.repmat(s.c, N_X, 1))
        if self.tension:
            t_val, t_first, _, _, _ = tension_functions(self.variant)
            t_only = t_val.map(nc)(s.XS, s.US, s.par[:6])  # 1 x nc
            t_g, t_jac = t_first.map(nc)(s.XS, s.US, s.par[:6])
            g = ca.vertcat(g, t_only.T)
            g_jac = ca.vertcat(g_jac, t_g.T)
            node.update(t_only=t_only, t_jac=t_jac)
        return g, g_jac, node

    def _constraint_jacobian(self, s: _Symbols, col: _Collocation, node: dict) -> ca.MX:
        """Sparse constraint Jacobian: triplets (row, col) with a constant (D part) or a node-function value."""
        nc, nd, itf = self.nc, self.n_defects, self.n_vars - 1
        _, _, _, _, jsp, _ = node_functions(self.variant, self.cost)
        jr, jc = np.array(jsp.get_triplet()[0]), np.array(jsp.get_triplet()[1])
        nj = jr.size
        x_index = np.concatenate([N_W * np.arange(nc), [N_W * nc]])  # first variable of each state node
        rows, cols, consts = [], [], []
        for r in range(N_X):  # D part: row 6 i + r, column of state r at node j
            rows.append(N_X * col.d_i + r)
            cols.append(x_index[col.d_j] + r)
            consts.append(col.d_v)
        n_const = sum(a.size for a in consts)
        node_of = np.repeat(np.arange(nc), nj)
        rows.append(N_X * node_of + np.tile(jr, nc))
        cols.append(N_W * node_of + np.tile(jc, nc))
        if self.free_tf:
            rows.append(np.arange(nd))
            cols.append(np.full(nd, itf))
        if self.tension:  # row 6 nc + i, columns of (x~_i, u~_i); no tf dependence
            tjc = np.array(tension_functions(self.variant)[3].get_triplet()[1])
            node_t = np.repeat(np.arange(nc), tjc.size)
            rows.append(nd + node_t)
            cols.append(N_W * node_t + np.tile(tjc, nc))
        rows, cols = np.concatenate(rows), np.concatenate(cols)
        jac_sp, jac_inv, jac_nnz = _coo_sparsity(self.n_con, self.n_vars, rows, cols)
        const_nz = np.zeros(jac_nnz)
        np.add.at(const_nz, jac_inv[:n_const], np.concatenate(consts))
        var_values = [ca.vec(node["jphi"] * ca.repmat(-s.c, nj, 1))]
        if self.free_tf:
            var_values.append(ca.vec(node["phi"] * ca.repmat(-TF_SCALE * s.half_frac, N_X, 1)))
        if self.tension:
            var_values.append(ca.vec(node["t_jac"]))
        n_var = rows.size - n_const
        a_jac = _assembly(jac_nnz, jac_inv[n_const:], np.arange(n_var), n_var)
        jac_nz = ca.DM(const_nz) + ca.mtimes(a_jac, ca.vertcat(*var_values))
        return ca.MX(jac_sp, jac_nz)

    def _objective_gradient(self, s: _Symbols, col: _Collocation, node: dict) -> ca.MX:
        """Dense objective gradient (controls only, plus tf when free)."""
        nc = self.nc
        grad_parts = [ca.vec(ca.vertcat(ca.DM.zeros(N_X, nc), node["gq"] * ca.repmat(s.cw, N_U, 1))),
                      ca.DM.zeros(N_X, 1)]
        if self.free_tf:
            grad_parts.append(TF_SCALE * (ca.mtimes(node["q"], (s.half_frac * ca.DM(col.weight).T).T) + s.par[7]))
        return ca.vertcat(*grad_parts) * s.par[10]

    def _lagrangian_hessian(self, s: _Symbols, col: _Collocation) -> ca.MX:
        """Lagrangian Hessian (upper triangle): node blocks, plus the tf column when tf is free."""
        nc, nd, itf, n = self.nc, self.n_defects, self.n_vars - 1, self.n_vars
        _, _, _, second, _, hsp = node_functions(self.variant, self.cost)
        hr, hc = np.array(hsp.get_triplet()[0]), np.array(hsp.get_triplet()[1])
        nh = hr.size
        lam_nodes = ca.reshape(s.lam_g[:nd], N_X, nc)
        a_obj = s.lam_f * s.par[10] * ca.DM(col.weight).T  # objective multiplier times quadrature weight, per node
        h_nodes, vt = second.map(nc)(s.XS, s.US, s.par[:6], lam_nodes, a_obj, s.par[8], s.par[9])
        node_h = np.repeat(np.arange(nc), nh)
        hrows = [N_W * node_h + np.tile(hr, nc)]
        hcols = [N_W * node_h + np.tile(hc, nc)]
        h_values = [ca.vec(h_nodes * ca.repmat(s.c, nh, 1))]
        if self.free_tf:
            # d2L / dtf~ dw_i = TF_SCALE fraction/2 (a w_i grad q - Jphi^T lam_i)  (vt already has a = lam_f w /cs)
            hrows.append(np.arange(N_W * nc))
            hcols.append(np.full(N_W * nc, itf))
            h_values.append(ca.vec(vt * ca.repmat(TF_SCALE * s.half_frac, N_W, 1)))
        if self.tension:  # sum_i nu_i d2 T~_i / dw_i^2 (block diagonal, no tf term)
            _, _, t_second, _, thsp = tension_functions(self.variant)
            thr, thc = np.array(thsp.get_triplet()[0]), np.array(thsp.get_triplet()[1])
            node_th = np.repeat(np.arange(nc), thr.size)
            hrows.append(N_W * node_th + np.tile(thr, nc))
            hcols.append(N_W * node_th + np.tile(thc, nc))
            h_values.append(ca.vec(t_second.map(nc)(s.XS, s.US, s.par[:6], s.lam_g[nd:].T)))
        hrows, hcols = np.concatenate(hrows), np.concatenate(hcols)
        hess_sp, hess_inv, hess_nnz = _coo_sparsity(n, n, hrows, hcols)
        a_hess = _assembly(hess_nnz, hess_inv, np.arange(hrows.size), hrows.size)
        return ca.MX(hess_sp, ca.mtimes(a_hess, ca.vertcat(*h_values)))

    def _define_functions(self, s: _Symbols, obj, g, g_jac, jac, grad, hess, node: dict):
        """The NLP and its derivative functions for IPOPT; cost terms and tensions for reporting."""
        z, par = s.z, s.par
        self.nlp = {"x": z, "p": par, "f": obj, "g": g}
        self.fn_grad_f = ca.Function("nlp_grad_f", [z, par], [obj, grad], ["x", "p"], ["f", "grad"])
        self.fn_jac_g = ca.Function("nlp_jac_g", [z, par], [g_jac, jac], ["x", "p"], ["g", "jac"])
        self.fn_hess_l = ca.Function("nlp_hess_l", [z, par, s.lam_f, s.lam_g], [hess],
                                     ["x", "p", "lam_f", "lam_g"], ["hess"])
        thrust = s.US[1:, :] * ca.DM(INPUT_SCALE[1:])
        energy = ca.mtimes(0.5 * ca.sum1(thrust**2), s.cw.T)
        reg = ca.mtimes((s.US[0, :] * INPUT_SCALE[0] - par[9]) ** 2, s.cw.T)
        # int sum |F_i| dt by the LGR quadrature: of |F| (fuel) and of the fuel cost's smoothed integrand
        delta = float(self.cost[1]) if self.cost[0] == "fuel" else 0.0
        fuel = ca.mtimes(ca.sum1(ca.fabs(thrust)), s.cw.T)
        fuel_smooth = ca.mtimes(ca.sum1(ca.sqrt(thrust**2 + delta**2) - delta), s.cw.T)
        self.cost_terms = ca.Function("cost_terms", [z, par], [energy, reg, s.tf, fuel, fuel_smooth])
        if self.tension:
            self.fn_tension = ca.Function("node_tensions", [z, par], [node["t_only"].T * TENSION_SCALE])

    def solver(self, warm: bool, tol: float | None = None, push: float = 1e-5):
        """IPOPT solver (cold, or warm start with bound pushes `push`; tolerance tol or the key's), created once
        per kind."""
        kind = (warm, tol, push if warm else None)
        if kind not in self._solvers:
            key_tol, max_iter, max_wall = self.solver_key
            tol = key_tol if tol is None else tol
            opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": tol,
                    "ipopt.acceptable_tol": max(1e-6, 100 * tol), "ipopt.acceptable_iter": 10,
                    "ipopt.max_iter": max_iter, "ipopt.max_wall_time": max_wall,
                    "ipopt.mu_strategy": "adaptive", "ipopt.linear_solver": "mumps",
                    "ipopt.mumps_pivot_order": 0, "ipopt.mumps_scaling": 0,  # AMD, no scaling: ~2x faster here
                    "ipopt.constr_viol_tol": 1e-8, "error_on_fail": False, "calc_lam_p": False,
                    "no_nlp_grad": True, "grad_f": self.fn_grad_f, "jac_g": self.fn_jac_g,
                    "hess_lag": self.fn_hess_l}
            if warm:
                opts.update({"ipopt.warm_start_init_point": "yes", "ipopt.warm_start_bound_push": push,
                             "ipopt.warm_start_slack_bound_push": push, "ipopt.warm_start_mult_bound_push": push,
                             "ipopt.mu_init": 1e-5})
            t0 = time.perf_counter()
            self._solvers[kind] = ca.nlpsol("lgr_warm" if warm else "lgr_cold", "ipopt", self.nlp, opts)
            self.build_time_s += time.perf_counter() - t0
        return self._solvers[kind]

    # --- packing between physical arrays and the scaled decision vector
    def pack(self, X: np.ndarray, U: np.ndarray, tf: float) -> np.ndarray:
        nc = self.nc
        W = np.hstack([X[:nc] / STATE_SCALE, U / INPUT_SCALE]).reshape(-1)
        parts = [W, X[nc] / STATE_SCALE]
        if self.free_tf:
            parts.append([tf / TF_SCALE])
        return np.concatenate(parts)

    def unpack(self, z, tf_fixed: float):
        z = np.asarray(z, dtype=float).reshape(-1)
        nc = self.nc
        W = z[:N_W * nc].reshape(nc, N_W)
        X = np.vstack([W[:, :N_X], z[N_W * nc:N_W * nc + N_X]]) * STATE_SCALE
        U = W[:, N_X:] * INPUT_SCALE
        tf = z[-1] * TF_SCALE if self.free_tf else tf_fixed
        return X, U, float(tf)

    def constraint_bounds(self, min_tension: float | None = None):
        """lbg, ubg: defects = 0; tension rows >= min_tension (N) when the constraint is built."""
        lbg, ubg = np.zeros(self.n_con), np.zeros(self.n_con)
        if self.tension:
            lbg[self.n_defects:] = (0.0 if min_tension is None else float(min_tension)) / TENSION_SCALE
            ubg[self.n_defects:] = np.inf
        return lbg, ubg

    def bounds(self, x_lower, x_upper, u_lower, u_upper, x0, xf, tf_bounds=None):
        nc = self.nc
        xl, xu = np.tile(x_lower, (nc + 1, 1)), np.tile(x_upper, (nc + 1, 1))
        xl[0] = xu[0] = x0
        xl[-1] = xu[-1] = xf
        ul, uu = np.tile(u_lower, (nc, 1)), np.tile(u_upper, (nc, 1))
        lb = self.pack(xl, ul, tf_bounds[0] if tf_bounds else 0.0)
        ub = self.pack(xu, uu, tf_bounds[1] if tf_bounds else 0.0)
        return lb, ub


def reference_nlp(tr: Transcription) -> dict:
    """The same NLP written plainly in SX (casadi differentiates it); for checking the structured derivatives."""
    z = ca.SX.sym("z", tr.n_vars)
    par = ca.SX.sym("par", N_PAR)
    f = ca.Function("nlp", [tr.nlp["x"], tr.nlp["p"]], [tr.nlp["f"], tr.nlp["g"][:tr.n_defects]]).expand()
    obj, g = f(z, par)
    if tr.tension:  # written independently: the model's tether force at each collocation point, scaled
        tfn = tsr_model.tether_force(tr.variant)
        rows = []
        for i in range(tr.nc):
            w = z[N_W * i:N_W * (i + 1)]
            rows.append(tfn(w[:N_X] * ca.DM(STATE_SCALE), w[N_X:] * ca.DM(INPUT_SCALE), par[:6])[0] / TENSION_SCALE)
        g = ca.vertcat(g, *rows)
    return {"x": z, "p": par, "f": obj, "g": g}
