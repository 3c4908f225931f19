"""Solving the approach OCP: the solver cache, the hp refinement loop (`Planner.plan / replan`) and its result.

One plan: validate the request (`_request`), pick the first mesh (the configured initial mesh, or the previous
plan's mesh cut at the replan time), then per mesh: build or fetch the NLP (SOLVER_CACHE), its initial point
(`_nlp_inputs`: kinematic guess, or the previous solution transferred primal and dual), solve with IPOPT, estimate
the error (`_solve_mesh`), and refine until the error is below tolerance (`_next_mesh`); the accepted mesh may be
solved once more to the tight IPOPT tolerance (polish). `_success` checks the solution and packs the PlanResult.
Size: ~500 lines, the refinement loop and its result in one place.
"""
from __future__ import annotations

import collections
import dataclasses
import math
import threading
import time
from typing import Callable

import numpy as np

from . import mesh_library
from .errors import PlannerConfigError
from .guesses import initial_guess, transfer_guess
from .mesh import Mesh, control_switches, refine_mesh, relative_error_scale
from .problem import PlannerConfig, _state, check_boundary_conditions, nlp_bounds, nlp_parameters
from .solution import CollocationSolution, _trajectory, dense_trajectory, node_tensions
from .transcription import INPUT_SCALE, STATE_SCALE, TENSION_SCALE, Transcription
from .build_cache import BuildCache
from .zoh_planner import ZohSolution, plan_zoh

SUCCESS_STATUSES = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
_IPOPT_REASONS = {
    "Infeasible_Problem_Detected": "the constraints cannot all be met: IPOPT converged to a point of local "
                                   "infeasibility (boundary conditions unreachable within the bounds and tf?)",
    "Maximum_Iterations_Exceeded": "IPOPT reached its iteration limit without converging",
    "Maximum_WallTime_Exceeded": "IPOPT reached its wall-time limit without converging",
    "Maximum_CpuTime_Exceeded": "IPOPT reached its CPU-time limit without converging",
    "Restoration_Failed": "IPOPT's feasibility restoration failed (likely infeasible or badly scaled request)",
    "Search_Direction_Becomes_Too_Small": "IPOPT stalled: the search direction became too small",
    "Diverging_Iterates": "IPOPT iterates diverged",
    "Error_In_Step_Computation": "IPOPT could not compute a step (singular KKT system)",
    "Invalid_Number_Detected": "a NaN or Inf appeared while evaluating the model",
    "Not_Enough_Degrees_Of_Freedom": "the problem has too few degrees of freedom (over-constrained)",
    "Infeasible_Problem_Detected_Locally": "the problem is locally infeasible",
}


# ------------------------------------------------------------------------------------- solver cache
class _SolverCache(BuildCache):
    """The LGR transcriptions by (mesh, model, free t_f, solver settings, tension constraint, cost)."""

    def __init__(self, size=48):
        super().__init__(size)

    def get(self, mesh: Mesh, variant: str, free_tf: bool, solver_key: tuple, tension: bool = False,
            cost: tuple = ("energy",)) -> Transcription:
        key = (mesh, variant, free_tf, solver_key, bool(tension), tuple(cost))
        return self.get_or_build(key, lambda: Transcription(mesh, variant, free_tf, solver_key, tension=bool(tension),
                                                            cost=cost))


SOLVER_CACHE = _SolverCache()


class _MeshMemory:
    """Last accepted mesh of each cold-planned problem (PlannerConfig.problem_key), shared by the process; the
    shipped meshes of the default plans (mesh_library) when the process has none yet. clear() forgets the process's
    meshes only."""

    def __init__(self, size=32):
        self._items: collections.OrderedDict = collections.OrderedDict()
        self._lock = threading.Lock()
        self.size = size

    def get(self, key) -> Mesh | None:
        """The last accepted mesh of this problem in the process, else the shipped one (mesh_library), or None."""
        with self._lock:
            mesh = self._items.get(key)
        return mesh if mesh is not None else mesh_library.lookup(key)

    def put(self, key, mesh: Mesh):
        with self._lock:
            self._items[key] = mesh
            self._items.move_to_end(key)
            while len(self._items) > self.size:
                self._items.popitem(last=False)

    def clear(self):
        with self._lock:
            self._items.clear()


MESH_MEMORY = _MeshMemory()


# ------------------------------------------------------------------------------------- result
@dataclasses.dataclass
class PlanResult:
    """Outcome of a plan. On failure `reason` says why in plain language and `trajectory` is None."""

    status: str  # "success" | "failure"
    reason: str
    ipopt_status: str
    model: str
    cost: float  # the objective's physical term: J = int 1/2 (F_Bx^2 + F_Bz^2 + F_M^2) dt [N^2 s] (cost
    # "energy") or int sum |F_i| dt [N s] with the smoothed |F| (cost "fuel")
    objective: float  # J + regularization + time term
    regularization: float  # eps * int (l_ddot0 - ref)^2 dt
    tf: float
    iterations: int  # IPOPT iterations, all refinement solves
    solve_time_s: float  # wall time of the whole plan (build, solve, refinement)
    mesh: Mesh | None
    mesh_history: list
    error_estimate: float
    mesh_converged: bool
    trajectory: object | None = None  # tsr_msgs_py.views.Trajectory on the nodes
    solution: CollocationSolution | None = None
    config: PlannerConfig | None = None
    warm_data: dict | None = None  # z, lam_x, lam_g for warm starts
    max_bound_violation: float = float("nan")
    cost_kind: str = "energy"  # PlannerConfig.cost
    energy_N2s: float = float("nan")  # int 1/2 sum F^2 dt, whatever the objective
    fuel_Ns: float = float("nan")  # int sum |F_i| dt (LGR quadrature of |F|), whatever the objective

    @property
    def ok(self) -> bool:
        return self.status == "success"

    def summary(self) -> dict:
        m = self.mesh.summary() if self.mesh is not None else {}
        if isinstance(self.solution, ZohSolution):  # zoh: one interval per control period
            m = {"intervals": self.solution.n, "nodes": self.solution.n + 1, "degree_max": 0}
        return {"status": self.status, "reason": self.reason, "ipopt_status": self.ipopt_status,
                "model": self.model, "cost": _num(self.cost), "objective": _num(self.objective),
                "regularization": _num(self.regularization), "tf": _num(self.tf),
                "solve_time_s": round(self.solve_time_s, 4), "iterations": self.iterations,
                "mesh_intervals": m.get("intervals", 0), "mesh_nodes": m.get("nodes", 0),
                "mesh_degree_max": m.get("degree_max", 0), "error_estimate": _num(self.error_estimate),
                "mesh_converged": self.mesh_converged, "refinements": max(0, len(self.mesh_history) - 1),
                "max_bound_violation": _num(self.max_bound_violation), "cost_kind": self.cost_kind,
                "energy_N2s": _num(self.energy_N2s), "fuel_Ns": _num(self.fuel_Ns)}

    def dense(self, dt: float = 1.0, start_time: float = 0.0):
        """Trajectory resampled every `dt` s, plus all collocation nodes and interval boundaries, from the collocation
        polynomials; controls are clipped to the bounds (the overshoot clipped is reported in info), xdot from the
        model. Including the nodes keeps a consumer's Hermite interpolation within ~1e-6 of the polynomials where
        the solution changes fast (the first seconds, bound junctions of phi)."""
        if not self.ok:
            raise RuntimeError(f"no trajectory: {self.reason}")
        if isinstance(self.solution, ZohSolution):  # ticks and period midpoints: the held controls exactly
            return self.solution.dense(self.config, self.trajectory.info, start_time)
        return dense_trajectory(self.solution, self.config, dt, self.trajectory.info, start_time)


def _num(v):
    """JSON-friendly float (None for NaN / inf)."""
    return None if v is None or not math.isfinite(v) else float(v)


def _failure(cfg: PlannerConfig, reason: str, ipopt_status="not_run", t0=None, history=None, iterations=0):
    """A failure PlanResult with its plain-language reason."""
    return PlanResult("failure", reason, ipopt_status, cfg.model, float("nan"), float("nan"), float("nan"),
                      float("nan"), iterations, time.perf_counter() - t0 if t0 else 0.0, None, history or [],
                      float("nan"), False, config=cfg)


# ------------------------------------------------------------------------------------- planner
@dataclasses.dataclass
class _Request:
    """Validated inputs of one plan."""

    x0: np.ndarray
    xf: np.ndarray
    tf_fixed: float  # s (the initial guess's tf when free)
    warm: "PlanResult | None"  # a previous successful plan to start from, else None
    t_offset: float  # s, time of x0 on the previous plan's clock


@dataclasses.dataclass
class _Refinement:
    """State of the refinement loop of one plan."""

    request: _Request
    deadline: float  # perf_counter time after which no new refinement starts
    polishing: bool  # this solve uses the tight IPOPT tolerance (else cfg.refine_ipopt_tol)
    iteration: int = 0  # refinement index of the current mesh (0: first mesh)
    first_solve: bool = True
    prev_sol: CollocationSolution | None = None  # last converged solution and its duals (warm start)
    prev_warm: dict | None = None
    history: list = dataclasses.field(default_factory=list)
    ipopt_iterations: int = 0

    @property
    def replan(self) -> bool:
        return self.request.warm is not None

    @property
    def warm_first_solve(self) -> bool:
        """The first solve of a replan: shifted guess, its own IPOPT tolerance and bound push."""
        return self.replan and self.first_solve


@dataclasses.dataclass
class _MeshSolve:
    """Outcome of one converged NLP solve on one mesh."""

    sol: CollocationSolution
    fuel_or_energy: float  # the objective's physical term: energy (cost "energy") or smoothed fuel (cost "fuel")
    reg: float
    objective: float
    ipopt_status: str
    max_error: float
    warm_data: dict
    errors: np.ndarray
    switches: dict  # fuel plans: intervals holding an unresolved thrust switch (mesh.control_switches)
    energy: float  # int 1/2 sum F^2 dt [N^2 s]
    fuel: float  # int sum |F| dt [N s] (LGR quadrature of |F|)


class Planner:
    """Solves the approach OCP with hp mesh refinement; reuses built NLPs (SOLVER_CACHE) across calls."""

    def __init__(self, config: PlannerConfig | None = None, progress: Callable[[dict], None] | None = None):
        self.config = config or PlannerConfig()
        self.progress = progress

    def plan(self, x0=None, tf: float | None = None, warm: PlanResult | None = None,
             t_offset: float = 0.0) -> PlanResult:
        """Plan from x0 (default: the config's initial state).

        tf: fixed final time (default config.tf_s; ignored with free tf). With `warm` (a previous successful
        result) the solve starts on its final mesh from its solution shifted by t_offset (the time of x0 on the
        previous plan's clock), primal and dual."""
        cfg = self.config
        t0 = time.perf_counter()
        request = self._request(x0, tf, warm, t_offset)
        if isinstance(request, str):
            return _failure(cfg, request, t0=t0)
        if cfg.transcription == "zoh":
            return plan_zoh(self, request, t0)
        if cfg.cost == "fuel" and request.warm is None:
            return self._fuel_by_continuation(request, t0)
        run = _Refinement(request, deadline=t0 + cfg.max_wall_time_s,
                          polishing=request.warm is not None or cfg.refine_ipopt_tol <= cfg.ipopt_tol)
        if request.warm is not None:
            run.prev_sol, run.prev_warm = request.warm.solution, request.warm.warm_data
        last = self._refine(run, self._first_mesh(request), t0)
        if isinstance(last, PlanResult):
            return last
        return self._success(run, last, t0)

    def replan(self, x0, t_offset: float, previous: PlanResult) -> PlanResult:
        """Replan from state x0 reached at time t_offset of `previous` (same capture time when tf is fixed)."""
        tf = None
        if not self.config.free_tf:
            tf = (previous.tf if previous is not None and previous.ok else self.config.tf_s) - float(t_offset)
        return self.plan(x0, tf=tf, warm=previous, t_offset=float(t_offset))

    def _fuel_by_continuation(self, request: _Request, t0: float) -> PlanResult:
        """Cold minimum-fuel plan: the energy plan, then the fuel cost with the smoothing delta of |F| lowered
        tenfold per stage (from 0.1 thrust_max) down to fuel_smoothing_N, each stage warm-started (primal and dual)
        on the initial mesh; only the last stage refines the mesh."""
        cfg = self.config
        deltas = []
        delta = 0.1 * cfg.thrust_max
        while delta > cfg.fuel_smoothing_N * (1 + 1e-9):
            deltas.append(delta)
            delta /= 10.0
        deltas.append(cfg.fuel_smoothing_N)
        stage_cfgs = [cfg.replace(cost="energy", max_refinements=0)] + [
            cfg.replace(fuel_smoothing_N=d, max_refinements=0, replan_tolerance_factor=1e9) for d in deltas[:-1]]
        prev, history, iterations = None, [], 0
        for stage in stage_cfgs:
            res = Planner(stage, self.progress).plan(request.x0, request.tf_fixed, warm=prev)
            history += res.mesh_history
            iterations += res.iterations
            if not res.ok:
                return dataclasses.replace(res, reason=f"fuel continuation ({stage.cost}, delta "
                                           f"{stage.fuel_smoothing_N:g} N): {res.reason}", config=cfg,
                                           mesh_history=history, iterations=iterations,
                                           solve_time_s=time.perf_counter() - t0)
            prev = res
        final = Planner(cfg.replace(replan_tolerance_factor=1.0), self.progress).plan(request.x0, request.tf_fixed,
                                                                                    warm=prev)
        history += final.mesh_history
        iterations += final.iterations
        return dataclasses.replace(final, mesh_history=history, iterations=iterations, config=cfg,
                                   solve_time_s=time.perf_counter() - t0)

    # --- steps of a plan
    def _request(self, x0, tf, warm, t_offset) -> _Request | str:
        """The validated request, or the reason why it cannot be planned."""
        cfg = self.config
        try:
            x0 = cfg.initial_state() if x0 is None else np.asarray(_state("initial state", x0))
        except PlannerConfigError as exc:
            return str(exc)
        xf = cfg.final_state()
        tf_fixed = cfg.tf_s if tf is None else float(tf)
        if not math.isfinite(tf_fixed) or tf_fixed <= 0:
            return f"final time tf={tf_fixed} s must be finite and > 0"
        reason = check_boundary_conditions(cfg, x0, xf, None if cfg.free_tf else tf_fixed)
        if reason:
            return "infeasible request: " + reason
        warm_ok = warm is not None and warm.ok and warm.warm_data is not None and warm.solution is not None and (
            isinstance(warm.solution, ZohSolution) == (cfg.transcription == "zoh"))  # a plan of the same kind
        return _Request(x0, xf, tf_fixed, warm if warm_ok else None, t_offset)

    def _first_mesh(self, request: _Request) -> Mesh:
        """The configured initial mesh; for a replan the previous mesh in absolute time, cut at t_offset."""
        cfg, warm, t_offset = self.config, request.warm, request.t_offset
        if warm is None:
            return cfg.initial_mesh()
        horizon = warm.tf if cfg.free_tf else request.tf_fixed + t_offset
        return warm.mesh.cut(min(max(t_offset / horizon, 0.0), 0.999)) if t_offset > 0 else warm.mesh

    def _refine(self, run: _Refinement, mesh: Mesh, t0: float) -> _MeshSolve | PlanResult:
        """Solve, estimate, refine until accepted; the last converged solve, or a failure PlanResult."""
        cfg = self.config
        while True:
            step = self._solve_mesh(run, mesh, t0)
            if isinstance(step, PlanResult):
                return step
            run.prev_sol, run.prev_warm = step.sol, step.warm_data
            if not self._accepted(run, step):
                refined = self._next_mesh(run, mesh, step)
                if refined is not None:
                    mesh = refined
                    run.iteration += 1
                    run.polishing = cfg.refine_ipopt_tol <= cfg.ipopt_tol
                    continue
            if run.polishing:
                return step
            run.polishing = True  # same mesh once more, tight tolerance

    def _acceptance_tolerance(self, run: _Refinement) -> float:
        """Error accepted on the current mesh: a replan's first mesh may be replan_tolerance_factor looser."""
        cfg = self.config
        return cfg.mesh_tolerance * (cfg.replan_tolerance_factor if run.replan and run.iteration == 0 else 1.0)

    def _accepted(self, run: _Refinement, step: _MeshSolve) -> bool:
        """Stop refining: error within tolerance, refinement limit reached or wall-time budget used."""
        resolved = step.max_error <= self._acceptance_tolerance(run) and not step.switches
        return resolved or run.iteration >= self.config.max_refinements or time.perf_counter() > run.deadline

    def _next_mesh(self, run: _Refinement, mesh: Mesh, step: _MeshSolve) -> Mesh | None:
        """The refined mesh, or None when refinement cannot continue (noted in the history). A cold plan's first
        step goes to the remembered mesh of the same problem, if any (reuse_mesh)."""
        cfg = self.config
        if cfg.reuse_mesh and not run.replan and run.iteration == 0:
            remembered = MESH_MEMORY.get(cfg.problem_key(run.request.tf_fixed))
            if remembered is not None and remembered != mesh:
                run.history[-1]["next_mesh"] = "remembered"
                return remembered
        try:
            return refine_mesh(mesh, step.errors, cfg.mesh_tolerance, cfg.degree_min, cfg.degree_max,
                               cfg.max_intervals, cfg.refine_safety, step.switches)
        except PlannerConfigError as exc:
            run.history[-1]["note"] = str(exc)
            return None

    def _nlp_inputs(self, run: _Refinement, tr: Transcription) -> tuple[dict, bool]:
        """IPOPT arguments (bounds, parameters, initial point) on the mesh of `tr`, and whether duals are warm."""
        cfg, req = self.config, run.request
        lbx, ubx = nlp_bounds(tr, cfg, req.x0, req.xf)
        lbg, ubg = tr.constraint_bounds(cfg.min_tether_tension_N)
        args = {"lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg, "p": nlp_parameters(cfg, req.tf_fixed)}
        if run.prev_sol is None:  # cold: kinematic guess
            tf_guess = req.tf_fixed if not cfg.free_tf else cfg.tf_s
            tn = tr.mesh.node_fractions() * tf_guess
            Xg, Ug = initial_guess(cfg, req.x0, req.xf, tf_guess, tn)
            args["x0"] = np.clip(tr.pack(Xg, Ug[:-1], tf_guess), lbx, ubx)
            return args, False
        # previous solution (shifted by t_offset on the first solve of a replan) on the new nodes
        shift = req.t_offset if run.warm_first_solve else 0.0
        tfg = req.tf_fixed if not cfg.free_tf else max(run.prev_sol.tf - shift, 1e-3)
        z0, lam_x0, lam_g0 = transfer_guess(run.prev_sol, run.prev_warm, tr, tfg, shift, cfg, req.x0, req.xf,
                                            cfg.replan_blend_s if shift > 0 else 0.0)
        args["x0"] = np.clip(z0, lbx, ubx)
        if lam_x0 is None or not cfg.warm_start_duals:
            return args, False
        args["lam_x0"], args["lam_g0"] = lam_x0, lam_g0
        return args, True

    def _ipopt_settings(self, run: _Refinement) -> tuple[float | None, float]:
        """IPOPT tolerance (None: the configured ipopt_tol) and warm-start bound push of the next solve.
        Intermediate meshes are solved to refine_ipopt_tol; a replan's first solve tolerates larger pushes off
        the bounds (measured best)."""
        if run.warm_first_solve:
            return self.config.replan_ipopt_tol, 1e-4
        return (None if run.polishing else self.config.refine_ipopt_tol), self.config.refine_bound_push

    def _solve_mesh(self, run: _Refinement, mesh: Mesh, t0: float) -> _MeshSolve | PlanResult:
        """One NLP solve on `mesh` and its error estimate (a history entry); a failure PlanResult if IPOPT fails."""
        cfg = self.config
        tr = SOLVER_CACHE.get(mesh, cfg.model, cfg.free_tf, cfg.solver_key(), cfg.tension_constrained, cfg.cost_key)
        args, warm_duals = self._nlp_inputs(run, tr)
        tol, push = self._ipopt_settings(run)
        solver = tr.solver(warm=warm_duals, tol=tol, push=push)
        run.first_solve = False
        out = solver(**args)
        stats = solver.stats()
        run.ipopt_iterations += int(stats.get("iter_count", 0))
        ipopt_status = str(stats.get("return_status", "unknown"))
        z = np.asarray(out["x"]).reshape(-1)
        X, U, tf_sol = tr.unpack(z, run.request.tf_fixed)
        energy, reg, _, fuel, fuel_smooth = (float(v) for v in tr.cost_terms(z, args["p"]))
        cost = energy if cfg.cost == "energy" else fuel_smooth  # the objective's physical term
        sol = CollocationSolution(mesh, tf_sol, X, U)
        entry = {"iteration": run.iteration, "intervals": mesh.n_intervals, "nodes": mesh.n_collocation + 1,
                 "degrees": list(mesh.degrees), "fractions": list(mesh.fractions), "ipopt_status": ipopt_status,
                 "ipopt_iterations": int(stats.get("iter_count", 0)), "cost": cost, "energy_N2s": energy,
                 "fuel_Ns": fuel, "tf": tf_sol,
                 "warm_start": warm_duals, "polish": run.polishing, "build_time_s": tr.build_time_s,
                 "solve_time_s": float(stats.get("t_wall_total", float("nan")))}
        if ipopt_status not in SUCCESS_STATUSES:
            entry["max_error"] = float("nan")
            self._record(run, entry)
            why = _IPOPT_REASONS.get(ipopt_status, "IPOPT did not converge")
            return _failure(cfg, f"{why} (IPOPT status {ipopt_status}, mesh iteration {run.iteration})",
                            ipopt_status, t0, run.history, run.ipopt_iterations)
        errors = sol.interval_errors(tr.f, cfg.params.vector(), relative_error_scale(sol))
        max_err = float(np.max(errors))
        entry["max_error"] = max_err
        self._record(run, entry)
        warm_data = {"mesh": mesh, "z": z, "lam_x": np.asarray(out["lam_x"]).reshape(-1),
                     "lam_g": np.asarray(out["lam_g"]).reshape(-1)}
        switches = (control_switches(sol, (1, 2, 3), 0.5 * cfg.thrust_max, cfg.switch_resolution_s)
                    if cfg.cost == "fuel" else {})
        if switches:
            entry["unresolved_switches"] = len(switches)
        return _MeshSolve(sol, cost, reg, float(out["f"]) * cfg.cost_scale, ipopt_status, max_err, warm_data,
                          errors, switches, energy, fuel)

    def _success(self, run: _Refinement, last: _MeshSolve, t0: float) -> PlanResult:
        """Check the accepted solution against its bounds and boundary conditions and pack the result."""
        cfg = self.config
        sol, max_err, ipopt_status = last.sol, last.max_error, last.ipopt_status
        converged = max_err <= self._acceptance_tolerance(run) and not last.switches
        violation = self._verify(sol, run.request.x0, run.request.xf)
        t_total = time.perf_counter() - t0
        if violation > 1e-5:
            return _failure(cfg, f"solution violates bounds or boundary conditions by {violation:.3g} (scaled) "
                                 f"although IPOPT reported {ipopt_status}", ipopt_status, t0, run.history,
                            run.ipopt_iterations)
        reason = "" if converged else (f"mesh error {max_err:.3g} (tolerance {cfg.mesh_tolerance:.3g}), "
                                       f"{len(last.switches)} unresolved thrust switch(es), after "
                                       f"{len(run.history) - 1} refinement(s) (limit or wall time reached)")
        info = {"model": cfg.model, "status": "success", "cost": last.fuel_or_energy, "objective": last.objective,
                "regularization": last.reg, "tf": sol.tf, "iterations": run.ipopt_iterations,
                "solve_time_s": t_total, "mesh_intervals": sol.mesh.n_intervals,
                "mesh_nodes": sol.mesh.n_collocation + 1, "error_estimate": max_err, "mesh_converged": converged,
                "ipopt_status": ipopt_status, "free_tf": cfg.free_tf, "deploy_reg_weight": cfg.deploy_reg_weight}
        if cfg.cost != "energy":  # (only then: the default plan's info stays as it was)
            info.update({"cost_kind": cfg.cost, "fuel_smoothing_N": cfg.fuel_smoothing_N})
        info.update({"energy_N2s": last.energy, "fuel_Ns": last.fuel})
        if cfg.tension_constrained:  # (only then: the default plan's info stays as it was)
            info.update({"min_tether_tension_N": cfg.min_tether_tension_N,
                         "tension_min_at_nodes_N": float(np.min(node_tensions(sol, cfg)))})
        if converged and not run.replan:
            MESH_MEMORY.put(cfg.problem_key(run.request.tf_fixed), sol.mesh)
        U_nodes = np.vstack([sol.U, np.clip(sol.final_control(), cfg.input_lower, cfg.input_upper)])
        traj = _trajectory(sol.node_times, sol.X, U_nodes, cfg, info)
        return PlanResult("success", reason, ipopt_status, cfg.model, last.fuel_or_energy, last.objective, last.reg,
                          sol.tf, run.ipopt_iterations, t_total, sol.mesh, run.history, max_err, converged, traj, sol,
                          cfg, last.warm_data, violation, cfg.cost, last.energy, last.fuel)

    def _verify(self, sol: CollocationSolution, x0, xf) -> float:
        """Largest scaled violation of the boundary conditions and bounds at the nodes."""
        cfg = self.config
        v = [np.max(np.abs(sol.X[0] - x0) / STATE_SCALE), np.max(np.abs(sol.X[-1] - xf) / STATE_SCALE)]
        v.append(np.max(np.maximum(sol.U - cfg.input_upper, cfg.input_lower - sol.U).clip(min=0) / INPUT_SCALE))
        with np.errstate(invalid="ignore"):
            xv = np.maximum(sol.X - cfg.state_upper, cfg.state_lower - sol.X).clip(min=0) / STATE_SCALE
        v.append(np.nanmax(xv))
        if cfg.tension_constrained:
            v.append(max(0.0, (cfg.min_tether_tension_N - float(np.min(node_tensions(sol, cfg)))) / TENSION_SCALE))
        return float(max(v))

    def _record(self, run: _Refinement, entry: dict):
        run.history.append(entry)
        if self.progress is not None:
            self.progress(entry)


def plan(config: PlannerConfig | None = None, **kwargs) -> PlanResult:
    """One-shot convenience: Planner(config).plan(**kwargs)."""
    return Planner(config).plan(**kwargs)
