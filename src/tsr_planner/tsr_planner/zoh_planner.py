"""Planning with the zero-order-hold transcription (PlannerConfig(transcription="zoh"), zoh.py).

A ZOH plan's controls are what the controller applies: one value per control period, held. Its solution
(`ZohSolution`) has the same reading interface as the LGR CollocationSolution (tf, X, evaluate) so that
accuracy.resimulate flies both the same way. Cold energy plan: the kinematic guess, one IPOPT solve. Cold fuel plan:
the energy plan, then the exact-L1 fuel NLP warm-started from it (F+ = max(F, 0), F- = max(-F, 0), the dynamics
multipliers carried over). Replan: the previous plan shifted to the new start on the controller's grid.
"""
from __future__ import annotations

import math
import time

import numpy as np

from tsr_plant import model as tsr_model

from . import models as planner_models
from .build_cache import BuildCache
from .guesses import initial_guess
from .problem import PlannerConfig
from .solution import _trajectory
from .transcription import STATE_SCALE
from .zoh import ZohTranscription, _rk4, applied_controls, period_grid, split_controls

SUCCESS_STATUSES = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


class ZohSolution:
    """States X (N+1, 6) at the ticks t_k and the applied controls U (N, 4), U[k] held over [t_k, t_k + dt_k)."""

    def __init__(self, dts: np.ndarray, X: np.ndarray, U: np.ndarray, cfg: PlannerConfig, V: np.ndarray | None = None):
        self.dts = np.asarray(dts, dtype=float)
        self.X, self.U = np.asarray(X, dtype=float), np.asarray(U, dtype=float)
        self.V = self.U if V is None else np.asarray(V, dtype=float)  # the stage controls (F+- split for fuel)
        self.node_times = np.concatenate([[0.0], np.cumsum(self.dts)])
        self.tf = float(self.node_times[-1])
        self.variant, self.p = cfg.model, cfg.params.vector()
        self.substeps = max(cfg.zoh_substeps, cfg.zoh_fine_substeps)  # inside a period (resampling only)
        self.mesh = None

    @property
    def n(self) -> int:
        return self.dts.size

    def period_of(self, t) -> np.ndarray:
        return np.clip(np.searchsorted(self.node_times, t, side="right") - 1, 0, self.n - 1)

    def evaluate(self, t) -> tuple[np.ndarray, np.ndarray]:
        """x (len(t), 6) and u (len(t), 4) at times t: u the held value, x integrated from the period's tick with
        the plan's own integrator (RK4, substeps over the part of the period)."""
        t = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.tf)
        k = self.period_of(t)
        h = t - self.node_times[k]
        step = _partial_step(self.variant, self.substeps).map(t.size)
        x = np.asarray(step(self.X[k].T, self.U[k].T, self.p, h[None, :])).T.reshape(t.size, 6)
        return x, self.U[k].copy()

    def final_control(self) -> np.ndarray:
        return self.U[-1].copy()

    def dense(self, cfg: PlannerConfig, info: dict, start_time: float = 0.0):
        """The trajectory to publish: the ticks and the period midpoints. The controller samples u* at the middle
        of its period, where this trajectory carries exactly the held u_k (both neighbours of a midpoint hold u_k),
        and the states at the ticks are the plan's."""
        mid = self.node_times[:-1] + 0.5 * self.dts
        t = np.concatenate([self.node_times, mid])
        order = np.argsort(t, kind="stable")
        x_mid, _ = self.evaluate(mid)
        X = np.vstack([self.X, x_mid])[order]
        U = np.vstack([self.U, self.U[-1:], self.U])[order]
        meta = dict(info)
        meta.update({"resampled_dt_s": float(np.max(self.dts)) / 2, "control_overshoot_clipped_scaled": 0.0})
        return _trajectory(t[order], X, np.clip(U, cfg.input_lower, cfg.input_upper), cfg, meta, start_time)


def _partial_step(variant: str, substeps: int):
    """(x, u, p, h) -> x after h with u held: the transcription's own integrator."""
    if planner_models.is_tsr(variant):
        return tsr_model.rk4_step(variant, substeps)
    return _rk4(planner_models.dynamics(variant), substeps)


class _ZohCache(BuildCache):
    """The built ZOH NLPs by (N, model, substeps, cost, solver key, compiled, fine periods and substeps)."""

    def __init__(self, size=16):
        super().__init__(size)

    def get(self, n: int, cfg: PlannerConfig, cost: str) -> ZohTranscription:
        key = (int(n), cfg.model, cfg.zoh_substeps, cost, cfg.solver_key()[:2], cfg.zoh_compile, cfg.zoh_fine_periods,
               cfg.zoh_fine_substeps)
        return self.get_or_build(key, lambda: ZohTranscription(
            n, cfg.model, cfg.zoh_substeps, cost, cfg.solver_key(), compiled=cfg.zoh_compile,
            fine_periods=cfg.zoh_fine_periods, fine_substeps=cfg.zoh_fine_substeps))


ZOH_CACHE = _ZohCache()


def _shifted_guess(prev: ZohSolution, prev_warm: dict, cfg: PlannerConfig, x0, dts, t_offset: float, cost: str):
    """Primal (X, V) and dynamics multipliers on the new grid from the previous plan at t + t_offset; the jump of
    the initial state fades out linearly over replan_blend_s."""
    t_new = t_offset + np.concatenate([[0.0], np.cumsum(dts)])
    X, _ = prev.evaluate(t_new)
    k_prev = prev.period_of(t_new[:-1] + 0.5 * dts)
    V = split_controls(prev.U[k_prev], cost)
    fade = np.clip(1.0 - (t_new - t_offset) / max(cfg.replan_blend_s, 1e-9), 0.0, 1.0)[:, None]
    X = X + fade * (np.asarray(x0) - X[0])
    lam_g = None
    if prev_warm is not None and prev_warm.get("lam_g") is not None:
        lam_g = prev_warm["lam_g"].reshape(prev.n, 6)[k_prev].reshape(-1)
    return X, V, lam_g


def plan_zoh(planner, request, t0: float):
    """A ZOH plan for a validated request (planner._request); returns a PlanResult."""
    from .planner import PlanResult, _failure

    cfg = planner.config
    dts = period_grid(request.tf_fixed, cfg.control_period_s)
    history, iterations = [], 0
    warm = request.warm
    if warm is not None and isinstance(warm.solution, ZohSolution):
        X, V, lam_g = _shifted_guess(warm.solution, warm.warm_data, cfg, request.x0, dts, request.t_offset, cfg.cost)
        stages = [(cfg.cost, X, V, lam_g, True)]
    else:
        X, U = initial_guess(cfg, request.x0, request.xf, request.tf_fixed, np.concatenate([[0.0], np.cumsum(dts)]))
        stages = [("energy", X, U[:-1], None, False)]
        if cfg.cost == "fuel":
            stages.append(("fuel", None, None, None, True))
    out = None
    for cost, X, V, lam_g, warm_start in stages:
        if X is None:  # continue from the previous stage (energy -> fuel)
            X, V, lam_g = out["X"], split_controls(out["U"], cost), out["lam_g"]
        out = _solve(cfg, request, dts, cost, X, V, lam_g, warm_start)
        iterations += out["iterations"]
        history.append(out["entry"])
        if planner.progress is not None:
            planner.progress(out["entry"])
        if out["status"] not in SUCCESS_STATUSES:
            return _failure(cfg, f"ZOH {cost} solve did not converge ({out['solver']} status {out['status']})",
                            out["status"], t0, history, iterations)
    sol = ZohSolution(dts, out["X"], out["U"], cfg, out["V"])
    violation = _verify(sol, cfg, request.x0, request.xf)
    if violation > 1e-5:
        return _failure(cfg, f"ZOH solution violates bounds or boundary conditions by {violation:.3g} (scaled)",
                        out["status"], t0, history, iterations)
    t_total = time.perf_counter() - t0
    error = out["entry"]["max_error"]
    converged = error <= cfg.zoh_tolerance
    reason = "" if converged else (f"integration error estimate {error:.3g} above zoh_tolerance "
                                   f"{cfg.zoh_tolerance:.3g}: raise zoh_substeps")
    physical = out["energy"] if cfg.cost == "energy" else out["fuel"]
    info = {"model": cfg.model, "status": "success", "cost": physical, "objective": out["objective"],
            "regularization": out["reg"], "tf": sol.tf, "iterations": iterations, "solve_time_s": t_total,
            "mesh_intervals": sol.n, "mesh_nodes": sol.n + 1, "error_estimate": error, "mesh_converged": converged,
            "ipopt_status": out["status"], "free_tf": False, "deploy_reg_weight": cfg.deploy_reg_weight,
            "transcription": "zoh", "control_period_s": cfg.control_period_s, "zoh_substeps": cfg.zoh_substeps,
            "cost_kind": cfg.cost, "energy_N2s": out["energy"], "fuel_Ns": out["fuel"]}
    traj = sol.dense(cfg, info)  # ticks and period midpoints (what the controller reads, see ZohSolution.dense)
    warm_data = {"z": out["z"], "lam_x": out["lam_x"], "lam_g": out["lam_g"]}
    return PlanResult("success", reason, out["status"], cfg.model, physical, out["objective"], out["reg"], sol.tf,
                      iterations, t_total, None, history, error, converged, traj, sol, cfg, warm_data, violation,
                      cfg.cost, out["energy"], out["fuel"])


def _solve(cfg: PlannerConfig, request, dts, cost: str, X, V, lam_g, warm_start: bool) -> dict:
    """One NLP solve of the ZOH problem with cost `cost` from (X, V) (and multipliers lam_g of the dynamics)."""
    tr = ZOH_CACHE.get(dts.size, cfg, cost)
    lbx, ubx = tr.bounds(cfg.state_lower, cfg.state_upper, cfg.input_lower, cfg.input_upper, request.x0, request.xf)
    p = tr.parameters(cfg.params.vector(), cfg.deploy_reg_weight, cfg.deploy_reg_ref, cfg.cost_scale, dts)
    args = {"x0": np.clip(tr.pack(X, V), lbx, ubx), "lbx": lbx, "ubx": ubx, "lbg": 0.0, "ubg": 0.0, "p": p}
    warm = warm_start and lam_g is not None and cfg.warm_start_duals
    if warm:
        args["lam_g0"], args["lam_x0"] = lam_g, np.zeros(tr.n_vars)
    solver = tr.solver("ipopt", warm=warm, push=cfg.refine_bound_push)
    t_solve = time.perf_counter()
    res = solver(**args)
    t_solve = time.perf_counter() - t_solve
    stats = solver.stats()
    status = str(stats.get("return_status", stats.get("success", "unknown")))
    z = np.asarray(res["x"]).reshape(-1)
    Xs, Vs = tr.unpack(z)
    energy, reg, fuel = (float(v) for v in tr.cost_terms(z, p))
    error = float(np.max(np.asarray(tr.integration_error(z, p)) / _error_scale(Xs)))
    physical = energy if cost == "energy" else fuel
    entry = {"iteration": 0, "intervals": int(dts.size), "nodes": int(dts.size) + 1, "cost": physical,
             "transcription": "zoh", "cost_kind": cost, "solver": "ipopt", "periods": int(dts.size),
             "substeps": cfg.zoh_substeps, "ipopt_status": status, "ipopt_iterations": int(stats.get("iter_count", 0)),
             "energy_N2s": energy, "fuel_Ns": fuel, "warm_start": warm, "build_time_s": tr.build_time_s,
             "solve_time_s": t_solve, "max_error": error}
    return {"status": status, "solver": "ipopt", "iterations": entry["ipopt_iterations"], "entry": entry,
            "z": z, "X": Xs, "V": Vs, "U": applied_controls(Vs, cost), "lam_g": np.asarray(res["lam_g"]).reshape(-1),
            "lam_x": np.asarray(res["lam_x"]).reshape(-1), "energy": energy, "reg": reg, "fuel": fuel,
            "objective": float(res["f"]) * cfg.cost_scale}


def _error_scale(X) -> np.ndarray:
    return np.maximum(np.max(np.abs(X), axis=0), STATE_SCALE)


def _verify(sol: ZohSolution, cfg: PlannerConfig, x0, xf) -> float:
    """Largest scaled violation of the boundary conditions and of the bounds on the applied values and the ticks."""
    v = [np.max(np.abs(sol.X[0] - x0) / STATE_SCALE), np.max(np.abs(sol.X[-1] - xf) / STATE_SCALE)]
    span = cfg.input_upper - cfg.input_lower
    v.append(np.max(np.maximum(sol.U - cfg.input_upper, cfg.input_lower - sol.U).clip(min=0) / span))
    with np.errstate(invalid="ignore"):
        v.append(np.nanmax(np.maximum(sol.X - cfg.state_upper, cfg.state_lower - sol.X).clip(min=0) / STATE_SCALE))
    return float(max(v)) if all(math.isfinite(a) for a in v) else math.inf
