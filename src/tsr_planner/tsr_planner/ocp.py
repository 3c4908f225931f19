"""Minimum-fuel approach trajectory of the tethered space robot (chapter section 5.2), pure core, no ROS.

Problem (eqs. 5.30-5.34), SI units:
    minimize   J = int_0^tf 1/2 (F_Bx^2 + F_Bz^2 + F_M^2) dt
               + eps * int_0^tf (l_ddot0 - a_ref)^2 dt        (small deploy regularization, see README)
               + w_t * tf                                     (free-tf mode only)
    subject to xdot = F(x, u; p)          the one CasADi model, tsr_plant.model.dynamics(variant)
               deploy_accel_min <= l_ddot0 <= deploy_accel_max   (planning limits [-0.2, -0.02] m/s^2)
               |F_Bx|, |F_Bz|, |F_M| <= thrust_max               (0.15 N)
               phi_min <= phi <= phi_max                         ([-1 deg, 1 deg])
               l >= min_tether_length_m
               T(x, u; p) >= min_tether_tension_N at every collocation point (optional, off by default;
                       T = tether tension at C, tsr_plant.model.tether_force(variant))
               x(0)  = x0 = scenario.initial_state() = [1 m, 10 m/s, 0, 0, 0, 0]
               x(tf) = xf = scenario.final_state(): C at (1000, -1000) m in the orbital frame, i.e.
                       l = 1414.21 m, theta = 45 deg, at rest (l_dot = theta_dot = 0), and the robot
                       attitude phi = 0 with phi_dot = 0 (all six components are imposed).

Transcription: Legendre-Gauss-Radau collocation (GPOPS-II form, see lgr.py) on a mesh of intervals with a
degree per interval; the NLP is built once per (mesh, variant, tf mode, solver options), cached, and solved with
IPOPT through casadi.nlpsol. Boundary conditions and bounds are variable bounds, model parameters and weights
are NLP parameters, so changing them does not rebuild anything. Variables and defects are scaled
(STATE_SCALE, INPUT_SCALE). hp mesh refinement (Patterson, Hager & Rao 2015, as in GPOPS-II): see `refine_mesh`.
"""
from __future__ import annotations

import collections
import dataclasses
import functools
import math
import threading
import time
from typing import Callable

import casadi as ca
import numpy as np

from tsr_plant import model as tsr_model
from tsr_plant import scenario

from . import lgr
from .transcription import INPUT_SCALE, STATE_SCALE, TENSION_SCALE, Transcription

N_X, N_U = 6, 4
# typical magnitudes: l ~ 1e3 m, l_dot ~ 10 m/s, theta ~ 1 rad, theta_dot ~ 1e-2 rad/s, phi, phi_dot ~ 1e-2
# variable scaling (STATE_SCALE, INPUT_SCALE, TF_SCALE) lives in transcription.py

# Chapter scenario default final time [s]; the choice is documented in README.md ("Final time").
DEFAULT_TF_S = 230.0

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


class PlannerConfigError(ValueError):
    """A planner setting, bound or boundary condition is not acceptable; the message says why."""


# ---------------------------------------------------------------------------------------------- mesh
@dataclasses.dataclass(frozen=True)
class Mesh:
    """Mesh on normalized time s = t / tf in [0, 1]: interval lengths (fractions, summing to 1) and LGR degrees."""

    fractions: tuple
    degrees: tuple

    def __post_init__(self):
        fr = np.asarray(self.fractions, dtype=float).reshape(-1)
        deg = tuple(int(d) for d in self.degrees)
        if fr.size == 0 or fr.size != len(deg):
            raise PlannerConfigError(f"mesh: {fr.size} fractions but {len(deg)} degrees")
        if not np.all(np.isfinite(fr)) or np.any(fr <= 0):
            raise PlannerConfigError("mesh: interval fractions must be finite and > 0")
        if min(deg) < 1:
            raise PlannerConfigError(f"mesh: degrees must be >= 1, got {min(deg)}")
        fr = fr / fr.sum()
        object.__setattr__(self, "fractions", tuple(float(round(v, 12)) for v in fr))
        object.__setattr__(self, "degrees", deg)

    @classmethod
    def uniform(cls, intervals: int, degree: int) -> "Mesh":
        return cls(tuple([1.0 / intervals] * intervals), tuple([degree] * intervals))

    @property
    def n_intervals(self) -> int:
        return len(self.degrees)

    @property
    def n_collocation(self) -> int:
        return int(sum(self.degrees))

    @property
    def boundaries(self) -> np.ndarray:
        b = np.concatenate([[0.0], np.cumsum(self.fractions)])
        b[-1] = 1.0
        return b

    @property
    def offsets(self) -> np.ndarray:
        """Index of each interval's first node (state and control)."""
        return np.concatenate([[0], np.cumsum(self.degrees)[:-1]]).astype(int)

    def node_fractions(self) -> np.ndarray:
        """Normalized times of the n_collocation + 1 state nodes (collocation points and the final point)."""
        b = self.boundaries
        s = [b[k] + (lgr.points(n) + 1.0) / 2.0 * self.fractions[k] for k, n in enumerate(self.degrees)]
        return np.concatenate(s + [[1.0]])

    def cut(self, s_cut: float, min_fraction: float = 0.05) -> "Mesh":
        """The part of the mesh after normalized time s_cut, renormalized to [0, 1]. The interval containing s_cut
        is truncated, or merged into the next one when less than min_fraction of it remains."""
        b = self.boundaries
        k = int(np.clip(np.searchsorted(b, s_cut, side="right") - 1, 0, self.n_intervals - 1))
        fr = [b[k + 1] - s_cut] + list(self.fractions[k + 1:])
        deg = [self.degrees[k]] + list(self.degrees[k + 1:])
        if len(fr) > 1 and fr[0] < min_fraction * self.fractions[k]:
            fr[1] += fr[0]
            fr, deg = fr[1:], deg[1:]
        return Mesh(tuple(fr), tuple(deg))

    def summary(self) -> dict:
        return {"intervals": self.n_intervals, "nodes": self.n_collocation + 1,
                "degree_min": min(self.degrees), "degree_max": max(self.degrees)}


# -------------------------------------------------------------------------------------------- config
def _finite(name, value):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise PlannerConfigError(f"{name}={value!r} is not a number") from None
    if not math.isfinite(v):
        raise PlannerConfigError(f"{name}={value!r} must be finite")
    return v


def _state(name, value):
    if value is None:
        return None
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise PlannerConfigError(f"{name} is not numeric: {value!r}") from None
    if arr.shape != (N_X,):
        raise PlannerConfigError(f"{name} must have {N_X} elements [l, l_dot, theta, theta_dot, phi, phi_dot], "
                                 f"got {arr.size}")
    bad = [tsr_model.STATE_NAMES[i] for i in range(N_X) if not math.isfinite(arr[i])]
    if bad:
        raise PlannerConfigError(f"{name} has non-finite component(s) {bad}: {arr.tolist()}")
    return tuple(float(v) for v in arr)


@dataclasses.dataclass(frozen=True)
class PlannerConfig:
    """All settings of the approach OCP. SI units; angles in rad. Validated on construction."""

    model: str = "coupled"  # "coupled" | "chapter" | "rod"
    params: tsr_model.Params = tsr_model.Params()
    x0: tuple | None = None  # None: scenario.initial_state()
    xf: tuple | None = None  # None: scenario.final_state()
    # bounds (planning limits of section 5.3)
    deploy_accel_min: float = scenario.PLANNING_LIMITS.deploy_accel_min  # m/s^2
    deploy_accel_max: float = scenario.PLANNING_LIMITS.deploy_accel_max  # m/s^2
    thrust_max: float = scenario.PLANNING_LIMITS.thrust_max  # N, each of F_Bx, F_Bz, F_M
    phi_min: float = -scenario.ATTITUDE_BOUND_RAD
    phi_max: float = scenario.ATTITUDE_BOUND_RAD
    min_tether_length_m: float = 0.1
    # optional path constraint: tether tension at C >= this [N] at every collocation point (None: off)
    min_tether_tension_N: float | None = None
    # final time
    free_tf: bool = False
    tf_s: float = DEFAULT_TF_S  # fixed tf, or the initial guess when free
    tf_min_s: float = 50.0  # free-tf bounds
    tf_max_s: float = 1000.0
    time_weight: float = 0.05  # free tf: cost per second of flight [N^2 s / s]
    # deploy-acceleration regularization: eps * int (l_ddot0 - ref)^2 dt, eps in N^2 s^4/m^2
    deploy_reg_weight: float = 0.1
    deploy_reg_ref: float = 0.0
    # mesh
    mesh_intervals: int = 12
    mesh_degree: int = 5
    mesh_grading: float = 2.0  # initial boundaries at (k / K)^grading * tf: finer near t = 0, where l is short
    degree_min: int = 3
    degree_max: int = 10
    mesh_tolerance: float = 1e-5  # max relative state error per interval
    max_refinements: int = 10
    refine_safety: float = 0.1  # refinement aims at refine_safety * mesh_tolerance
    refine_ipopt_tol: float = 1e-8  # IPOPT tolerance on meshes before the last; if looser than ipopt_tol, the
    # accepted mesh is polished to ipopt_tol (measured: no gain here, so off by default)
    replan_blend_s: float = 30.0  # replan guess: the initial-state jump fades out over this time [s]
    replan_ipopt_tol: float = 1e-8  # IPOPT tolerance of a replan's first (warm) solve
    replan_tolerance_factor: float = 3.0  # a warm replan accepts its first mesh if error <= factor * mesh_tolerance
    max_intervals: int = 120
    # solver
    ipopt_tol: float = 1e-8
    max_iter: int = 1000
    max_wall_time_s: float = 20.0  # per IPOPT call, and no new refinement starts after it in total
    cost_scale: float = 1e-2  # objective divided by this (typical J) for IPOPT
    warm_start_duals: bool = True  # replans and refinement steps start IPOPT from transferred multipliers

    def __post_init__(self):
        if self.model not in tsr_model.VARIANTS:
            raise PlannerConfigError(f"model={self.model!r}: choose one of {tsr_model.VARIANTS}")
        if not isinstance(self.params, tsr_model.Params):
            raise PlannerConfigError("params must be a tsr_plant.model.Params")
        object.__setattr__(self, "x0", _state("x0 (initial state)", self.x0))
        object.__setattr__(self, "xf", _state("xf (final state)", self.xf))
        for name in ("deploy_accel_min", "deploy_accel_max", "thrust_max", "phi_min", "phi_max",
                     "min_tether_length_m", "tf_s", "tf_min_s", "tf_max_s", "time_weight", "deploy_reg_weight",
                     "deploy_reg_ref", "mesh_grading", "refine_safety", "refine_ipopt_tol", "replan_ipopt_tol", "replan_tolerance_factor", "replan_blend_s", "mesh_tolerance", "ipopt_tol", "max_wall_time_s", "cost_scale"):
            object.__setattr__(self, name, _finite(name, getattr(self, name)))
        for name in ("mesh_intervals", "mesh_degree", "degree_min", "degree_max", "max_refinements",
                     "max_intervals", "max_iter"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) and not float(v).is_integer():
                raise PlannerConfigError(f"{name}={v!r} must be an integer")
            object.__setattr__(self, name, int(v))
        if self.deploy_accel_min > self.deploy_accel_max:
            raise PlannerConfigError(f"deploy acceleration bounds: min {self.deploy_accel_min} > max "
                                     f"{self.deploy_accel_max} m/s^2")
        if self.thrust_max <= 0:
            raise PlannerConfigError(f"thrust_max={self.thrust_max} N must be > 0")
        if self.phi_min > self.phi_max:
            raise PlannerConfigError(f"attitude bounds: phi_min {self.phi_min} > phi_max {self.phi_max} rad")
        if self.min_tether_tension_N is not None:
            if isinstance(self.min_tether_tension_N, bool):
                raise PlannerConfigError("min_tether_tension_N must be a number >= 0 or None")
            v = _finite("min_tether_tension_N", self.min_tether_tension_N)
            if v < 0:
                raise PlannerConfigError(f"min_tether_tension_N={v} N must be >= 0 (or None: no tension constraint)")
            object.__setattr__(self, "min_tether_tension_N", v)
        if self.min_tether_length_m <= 0:
            raise PlannerConfigError("min_tether_length_m must be > 0 (the model is singular at l = 0)")
        if self.tf_s <= 0:
            raise PlannerConfigError(f"tf_s={self.tf_s} s must be > 0")
        if not 0 < self.tf_min_s <= self.tf_max_s:
            raise PlannerConfigError(f"free-tf bounds must satisfy 0 < tf_min_s <= tf_max_s, got "
                                     f"[{self.tf_min_s}, {self.tf_max_s}] s")
        if self.time_weight < 0 or self.deploy_reg_weight < 0:
            raise PlannerConfigError("time_weight and deploy_reg_weight must be >= 0")
        if not 1 <= self.degree_min <= self.mesh_degree <= self.degree_max:
            raise PlannerConfigError(f"mesh degrees must satisfy 1 <= degree_min <= mesh_degree <= degree_max, got "
                                     f"{self.degree_min}, {self.mesh_degree}, {self.degree_max}")
        if self.degree_min < 2:
            raise PlannerConfigError("degree_min must be >= 2 (the error estimate needs a non-constant control)")
        if not 1 <= self.mesh_intervals <= self.max_intervals:
            raise PlannerConfigError(f"mesh_intervals={self.mesh_intervals} must be in [1, max_intervals="
                                     f"{self.max_intervals}]")
        if not 0.2 <= self.mesh_grading <= 5.0:
            raise PlannerConfigError(f"mesh_grading={self.mesh_grading} must be in [0.2, 5]")
        if self.mesh_tolerance <= 0 or self.ipopt_tol <= 0 or self.max_wall_time_s <= 0 or self.cost_scale <= 0:
            raise PlannerConfigError("mesh_tolerance, ipopt_tol, max_wall_time_s and cost_scale must be > 0")
        if self.max_refinements < 0 or self.max_iter < 1:
            raise PlannerConfigError("max_refinements must be >= 0 and max_iter >= 1")

    def replace(self, **changes) -> "PlannerConfig":
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise PlannerConfigError(f"unknown planner setting(s) {sorted(unknown)}")
        return dataclasses.replace(self, **changes)

    def initial_state(self) -> np.ndarray:
        return np.array(self.x0) if self.x0 is not None else scenario.initial_state()

    def final_state(self) -> np.ndarray:
        return np.array(self.xf) if self.xf is not None else scenario.final_state()

    @property
    def input_lower(self) -> np.ndarray:
        t = self.thrust_max
        return np.array([self.deploy_accel_min, -t, -t, -t])

    @property
    def input_upper(self) -> np.ndarray:
        t = self.thrust_max
        return np.array([self.deploy_accel_max, t, t, t])

    @property
    def state_lower(self) -> np.ndarray:
        return np.array([self.min_tether_length_m, -np.inf, -np.inf, -np.inf, self.phi_min, -np.inf])

    @property
    def state_upper(self) -> np.ndarray:
        return np.array([np.inf, np.inf, np.inf, np.inf, self.phi_max, np.inf])

    def initial_mesh(self) -> Mesh:
        b = (np.arange(self.mesh_intervals + 1) / self.mesh_intervals) ** self.mesh_grading
        return Mesh(tuple(np.diff(b)), tuple([self.mesh_degree] * self.mesh_intervals))

    def solver_key(self) -> tuple:
        """Settings baked into a built solver (everything else is a runtime input)."""
        return (self.ipopt_tol, self.max_iter, self.max_wall_time_s)

    @property
    def tension_constrained(self) -> bool:
        """The tension path constraint is on: a different NLP (more rows), so part of the solver cache key; its
        value is a runtime bound (lbg) like every other bound."""
        return self.min_tether_tension_N is not None


# ------------------------------------------------------------------------ boundary-condition checks
def deploy_distance_range(v0: float, vf: float, tf: float, a_min: float, a_max: float):
    """Range [D_min, D_max] of tether paid out in tf from rate v0 to vf with a_min <= l_ddot0 <= a_max,
    or None when the rate change itself is impossible (bang-bang extremes of the double integrator)."""
    dv = vf - v0
    if not (a_min * tf - 1e-9 <= dv <= a_max * tf + 1e-9):
        return None
    if a_max - a_min < 1e-12:
        d = v0 * tf + 0.5 * a_min * tf**2
        return d, d

    def distance(a_first, a_second):
        t1 = min(max((dv - a_second * tf) / (a_first - a_second), 0.0), tf)
        v1 = v0 + a_first * t1
        return v0 * t1 + 0.5 * a_first * t1**2 + v1 * (tf - t1) + 0.5 * a_second * (tf - t1) ** 2

    return distance(a_min, a_max), distance(a_max, a_min)


def check_boundary_conditions(cfg: PlannerConfig, x0: np.ndarray, xf: np.ndarray, tf: float | None) -> str | None:
    """Plain-language reason why the boundary conditions cannot be met, or None if no obvious obstruction.

    Necessary conditions only: bounds at the end points and the tether kinematics l_ddot = l_ddot0."""
    slack = 1e-3 * max(abs(cfg.phi_min), abs(cfg.phi_max), 1e-9)  # bounds tolerance (nodes sit on the bound)
    for name, x in (("initial", x0), ("final", xf)):
        if not cfg.phi_min - slack <= x[4] <= cfg.phi_max + slack:
            return (f"{name} attitude phi={math.degrees(x[4]):.3f} deg is outside the bound "
                    f"[{math.degrees(cfg.phi_min):.3f}, {math.degrees(cfg.phi_max):.3f}] deg")
        if x[0] < cfg.min_tether_length_m:
            return f"{name} tether length {x[0]:.4g} m is below min_tether_length_m={cfg.min_tether_length_m} m"
    dist = xf[0] - x0[0]
    a_lo, a_hi = cfg.deploy_accel_min, cfg.deploy_accel_max

    def feasible(t):
        rng = deploy_distance_range(x0[1], xf[1], t, a_lo, a_hi)
        return rng is not None and rng[0] - 1e-6 <= dist <= rng[1] + 1e-6, rng

    if tf is not None:
        ok, rng = feasible(tf)
        if not ok:
            if rng is None:
                return (f"tether rate cannot change from {x0[1]:.4g} to {xf[1]:.4g} m/s in tf={tf:.4g} s with "
                        f"deploy acceleration in [{a_lo}, {a_hi}] m/s^2")
            return (f"tether length cannot go from {x0[0]:.4g} to {xf[0]:.4g} m (rate {x0[1]:.4g} -> {xf[1]:.4g} "
                    f"m/s) in tf={tf:.4g} s: with deploy acceleration in [{a_lo}, {a_hi}] m/s^2 the paid-out "
                    f"length must be in [{rng[0]:.1f}, {rng[1]:.1f}] m, needed {dist:.1f} m")
        return None
    grid = np.linspace(cfg.tf_min_s, cfg.tf_max_s, 400)
    if not any(feasible(t)[0] for t in grid):
        return (f"no final time in [{cfg.tf_min_s}, {cfg.tf_max_s}] s lets the tether go from {x0[0]:.4g} m at "
                f"{x0[1]:.4g} m/s to {xf[0]:.4g} m at {xf[1]:.4g} m/s with deploy acceleration in "
                f"[{a_lo}, {a_hi}] m/s^2")
    return None


def feasible_tf_range(cfg: PlannerConfig, x0=None, xf=None, lo=1.0, hi=2000.0, n=4000):
    """[tf_lo, tf_hi] s for which the tether kinematics allow the boundary conditions (None if none)."""
    x0 = cfg.initial_state() if x0 is None else np.asarray(x0, float)
    xf = cfg.final_state() if xf is None else np.asarray(xf, float)
    ok = []
    for t in np.linspace(lo, hi, n):
        rng = deploy_distance_range(x0[1], xf[1], t, cfg.deploy_accel_min, cfg.deploy_accel_max)
        if rng is not None and rng[0] <= xf[0] - x0[0] <= rng[1]:
            ok.append(t)
    return (min(ok), max(ok)) if ok else None


# ----------------------------------------------------------------------------- collocation solution
class CollocationSolution:
    """States and controls on an LGR mesh, with their collocation (Lagrange) polynomials.

    X (n_collocation + 1, 6) at the state nodes, U (n_collocation, 4) at the collocation points."""

    def __init__(self, mesh: Mesh, tf: float, X: np.ndarray, U: np.ndarray):
        self.mesh, self.tf = mesh, float(tf)
        self.X = np.asarray(X, dtype=float).reshape(mesh.n_collocation + 1, N_X)
        self.U = np.asarray(U, dtype=float).reshape(mesh.n_collocation, N_U)

    @property
    def node_times(self) -> np.ndarray:
        return self.mesh.node_fractions() * self.tf

    @property
    def interval_times(self) -> np.ndarray:
        return self.mesh.boundaries * self.tf

    def interval_of(self, t: np.ndarray) -> np.ndarray:
        b = self.interval_times
        return np.clip(np.searchsorted(b, t, side="right") - 1, 0, self.mesh.n_intervals - 1)

    def evaluate(self, t) -> tuple[np.ndarray, np.ndarray]:
        """x (len(t), 6) and u (len(t), 4) from the interval polynomials (held outside [0, tf])."""
        t = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.tf)
        k_of = self.interval_of(t)
        xs, us = np.empty((t.size, N_X)), np.empty((t.size, N_U))
        b, off = self.interval_times, self.mesh.offsets
        for k in np.unique(k_of):
            sel = k_of == k
            n = self.mesh.degrees[k]
            tau = 2.0 * (t[sel] - b[k]) / (b[k + 1] - b[k]) - 1.0
            xs[sel] = lgr.lagrange_matrix(lgr.support(n), tau) @ self.X[off[k]:off[k] + n + 1]
            us[sel] = lgr.lagrange_matrix(lgr.points(n), tau) @ self.U[off[k]:off[k] + n]
        return xs, us

    def final_control(self) -> np.ndarray:
        """Control at tf, which is not a collocation point: the last collocation value, held (extrapolating
        the control polynomial to tf is unreliable)."""
        return self.U[-1].copy()

    def interval_errors(self, f: ca.Function, p: np.ndarray, scale: np.ndarray, extra: int = 1) -> np.ndarray:
        """Max relative state error per interval (GPOPS-II estimate).

        On each interval of degree N, take M = N + extra LGR points, evaluate the state and control
        polynomials there, integrate the dynamics with the degree-M LGR integration matrix from the interval
        start, and compare with the state polynomial at the M points after -1. Relative to
        scale_i = max(max_t |x_i|, STATE_SCALE_i)."""
        b, off = self.interval_times, self.mesh.offsets
        taus, blocks = [], []
        for k, n in enumerate(self.mesh.degrees):
            m = n + extra
            tau = lgr.points(m)
            blocks.append((k, n, m))
            taus.append(tau)
        # all dynamics evaluations in one mapped call
        xe, ue, x_end = [], [], []
        for (k, n, m), tau in zip(blocks, taus):
            xk, uk = self.X[off[k]:off[k] + n + 1], self.U[off[k]:off[k] + n]
            lx, lu, lend = _error_matrices(n, m)
            xe.append(lx @ xk)
            ue.append(lu @ uk)
            x_end.append(lend @ xk)
        fx = np.asarray(f(np.vstack(xe).T, np.vstack(ue).T, p)).T
        errs = np.empty(self.mesh.n_intervals)
        pos = 0
        for (k, n, m), xi, xend in zip(blocks, xe, x_end):
            h = b[k + 1] - b[k]
            x_int = xi[0] + 0.5 * h * lgr.integration_matrix(m) @ fx[pos:pos + m]
            pos += m
            errs[k] = np.max(np.abs(x_int - xend) / scale)
        return errs


@functools.lru_cache(maxsize=None)
def _error_matrices(n: int, m: int):
    """Degree-n state / control polynomials evaluated at the m LGR points, and the state at the m support points
    after -1."""
    tau = lgr.points(m)
    return (lgr.lagrange_matrix(lgr.support(n), tau), lgr.lagrange_matrix(lgr.points(n), tau),
            lgr.lagrange_matrix(lgr.support(n), lgr.support(m)[1:]))


def relative_error_scale(sol: CollocationSolution) -> np.ndarray:
    return np.maximum(np.max(np.abs(sol.X), axis=0), STATE_SCALE)


def refine_mesh(mesh: Mesh, errors: np.ndarray, tol: float, degree_min: int, degree_max: int,
                max_intervals: int, safety: float = 1.0) -> Mesh:
    """ph refinement (Patterson, Hager & Rao 2015; GPOPS-II's default): for each interval with error e > tol,
    the degree increase that should bring e below tol at a p-convergence rate of N^-P is
        P = ceil(log(e / tol) / log(N)).
    If N + P <= degree_max the degree is raised (the solution is smooth enough for p-refinement); otherwise the
    interval is split into B = max(ceil((N + P) / degree_min), 2) equal intervals of degree degree_min
    (h-refinement where a higher degree does not pay, e.g. around control switches). `safety` < 1 aims below
    tol (the estimate is not monotone in N), which saves refinement iterations."""
    fr, deg = [], []
    for f_k, n, e in zip(mesh.fractions, mesh.degrees, errors):
        if e <= tol:
            fr.append(f_k)
            deg.append(n)
            continue
        p_inc = max(1, int(math.ceil(math.log(e / (safety * tol)) / math.log(max(n, 2)))))
        if n + p_inc <= degree_max:
            fr.append(f_k)
            deg.append(n + p_inc)
        else:
            b = max(int(math.ceil((n + p_inc) / degree_min)), 2)
            fr.extend([f_k / b] * b)
            deg.extend([degree_min] * b)
    if len(deg) > max_intervals:
        raise PlannerConfigError(f"mesh refinement needs {len(deg)} intervals > max_intervals={max_intervals}")
    return Mesh(tuple(fr), tuple(deg))


# ------------------------------------------------------------------------------ NLP transcription
def nlp_parameters(cfg: PlannerConfig, tf_fixed: float) -> np.ndarray:
    """NLP parameter vector (see transcription.py)."""
    time_weight = cfg.time_weight if cfg.free_tf else 0.0
    return np.concatenate([cfg.params.vector(), [tf_fixed, time_weight, cfg.deploy_reg_weight,
                                                 cfg.deploy_reg_ref, 1.0 / cfg.cost_scale]])


def nlp_bounds(tr: Transcription, cfg: PlannerConfig, x0, xf):
    return tr.bounds(cfg.state_lower, cfg.state_upper, cfg.input_lower, cfg.input_upper, x0, xf,
                     (cfg.tf_min_s, cfg.tf_max_s) if tr.free_tf else None)


class _SolverCache:
    """LRU cache of built transcriptions, shared by all planners of the process (thread safe)."""

    def __init__(self, size=48):
        self._items: collections.OrderedDict = collections.OrderedDict()
        self._lock = threading.Lock()
        self.size = size
        self.hits = self.misses = 0

    def get(self, mesh: Mesh, variant: str, free_tf: bool, solver_key: tuple, tension: bool = False) -> Transcription:
        key = (mesh, variant, free_tf, solver_key, bool(tension))
        with self._lock:
            if key in self._items:
                self._items.move_to_end(key)
                self.hits += 1
                return self._items[key]
        tr = Transcription(mesh, variant, free_tf, solver_key, tension=bool(tension))  # build outside the lock
        with self._lock:
            self.misses += 1
            self._items[key] = tr
            while len(self._items) > self.size:
                self._items.popitem(last=False)
        return tr

    def clear(self):
        with self._lock:
            self._items.clear()


SOLVER_CACHE = _SolverCache()


# ------------------------------------------------------------------------------------- guesses
def initial_guess(cfg: PlannerConfig, x0: np.ndarray, xf: np.ndarray, tf: float,
                  times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Kinematic guess at `times`: l a cubic meeting l, l_dot at both ends (its acceleration, clipped to the
    deploy bounds, is the l_ddot0 guess), theta a smoothstep from theta0 to thetaf (rate zero at both ends),
    phi linear between its end values, thrusts zero."""
    s = np.clip(np.asarray(times, dtype=float) / tf, 0.0, 1.0)
    l0, v0, lf, vf = x0[0], x0[1], xf[0], xf[1]
    c2 = 3 * (lf - l0) - (2 * v0 + vf) * tf
    c3 = -2 * (lf - l0) + (v0 + vf) * tf
    l = l0 + v0 * tf * s + c2 * s**2 + c3 * s**3
    l_dot = v0 + (2 * c2 * s + 3 * c3 * s**2) / tf
    l_ddot = (2 * c2 + 6 * c3 * s) / tf**2
    smooth, dsmooth = 3 * s**2 - 2 * s**3, (6 * s - 6 * s**2) / tf
    th = x0[2] + (xf[2] - x0[2]) * smooth
    th_dot = (xf[2] - x0[2]) * dsmooth + x0[3] * (1 - s) ** 2
    ph = x0[4] + (xf[4] - x0[4]) * s
    ph_dot = np.full_like(s, (xf[4] - x0[4]) / tf)
    X = np.column_stack([np.maximum(l, cfg.min_tether_length_m), l_dot, th, th_dot,
                         np.clip(ph, cfg.phi_min, cfg.phi_max), ph_dot])
    U = np.zeros((s.size, N_U))
    U[:, 0] = np.clip(l_ddot, cfg.deploy_accel_min, cfg.deploy_accel_max)
    return X, U


# ------------------------------------------------------------------------------------- result
@dataclasses.dataclass
class PlanResult:
    """Outcome of a plan. On failure `reason` says why in plain language and `trajectory` is None."""

    status: str  # "success" | "failure"
    reason: str
    ipopt_status: str
    model: str
    cost: float  # fuel J = int 1/2 (F_Bx^2 + F_Bz^2 + F_M^2) dt [N^2 s]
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

    @property
    def ok(self) -> bool:
        return self.status == "success"

    def summary(self) -> dict:
        m = self.mesh.summary() if self.mesh is not None else {}
        return {"status": self.status, "reason": self.reason, "ipopt_status": self.ipopt_status,
                "model": self.model, "cost": _num(self.cost), "objective": _num(self.objective),
                "regularization": _num(self.regularization), "tf": _num(self.tf),
                "solve_time_s": round(self.solve_time_s, 4), "iterations": self.iterations,
                "mesh_intervals": m.get("intervals", 0), "mesh_nodes": m.get("nodes", 0),
                "mesh_degree_max": m.get("degree_max", 0), "error_estimate": _num(self.error_estimate),
                "mesh_converged": self.mesh_converged, "refinements": max(0, len(self.mesh_history) - 1),
                "max_bound_violation": _num(self.max_bound_violation)}

    def dense(self, dt: float = 1.0, start_time: float = 0.0):
        """Trajectory resampled every `dt` s, plus all collocation nodes and interval boundaries, from the collocation
        polynomials; controls are clipped to the bounds (the overshoot clipped is reported in info), xdot from the
        model. Including the nodes keeps a consumer's Hermite interpolation within ~1e-6 of the polynomials where
        the solution changes fast (the first seconds, bound junctions of phi)."""
        if not self.ok:
            raise RuntimeError(f"no trajectory: {self.reason}")
        return dense_trajectory(self.solution, self.config, dt, self.trajectory.info, start_time)


def node_tensions(sol: CollocationSolution, cfg: PlannerConfig) -> np.ndarray:
    """Tether tension at C [N] at the collocation points (where the optional constraint is imposed)."""
    t = tsr_model.tether_force(cfg.model)(sol.X[:-1].T, sol.U.T, cfg.params.vector())
    return np.asarray(t)[0]


def _num(v):
    return None if v is None or not math.isfinite(v) else float(v)


def _trajectory(t, X, U, cfg: PlannerConfig, info: dict, start_time: float = 0.0):
    from tsr_msgs_py.views import Trajectory

    f = tsr_model.dynamics(cfg.model)
    xd = np.asarray(f(X.T, U.T, cfg.params.vector())).T
    return Trajectory(t, X, U, xd, info, start_time)


def dense_trajectory(sol: CollocationSolution, cfg: PlannerConfig, dt: float = 1.0, info=None,
                     start_time: float = 0.0):
    if not dt > 0:
        raise ValueError(f"dt={dt} must be > 0")
    grid = np.concatenate([np.arange(0.0, sol.tf, dt), sol.interval_times, sol.node_times, [sol.tf]])
    grid = np.unique(np.round(grid, 9))
    keep = np.concatenate([[True], np.diff(grid) > 1e-6])
    grid = grid[keep]
    X, U = sol.evaluate(grid)
    lo, hi = cfg.input_lower, cfg.input_upper
    overshoot = float(np.max(np.maximum(U - hi, lo - U).clip(min=0) / INPUT_SCALE))
    U = np.clip(U, lo, hi)
    meta = dict(info or {})
    meta.update({"resampled_dt_s": float(dt), "control_overshoot_clipped_scaled": overshoot})
    return _trajectory(grid, X, U, cfg, meta, start_time)


def _failure(cfg: PlannerConfig, reason: str, ipopt_status="not_run", t0=None, history=None, iterations=0):
    return PlanResult("failure", reason, ipopt_status, cfg.model, float("nan"), float("nan"), float("nan"),
                      float("nan"), iterations, time.perf_counter() - t0 if t0 else 0.0, None, history or [],
                      float("nan"), False, config=cfg)


def _node_quadrature(mesh: Mesh, tf: float) -> tuple[np.ndarray, np.ndarray]:
    """Per collocation point: LGR weight w_i and c_i w_i with c_i = h_k / 2 (the quadrature factor)."""
    w = np.concatenate([lgr.weights(n) for n in mesh.degrees])
    c = np.concatenate([np.full(n, 0.5 * tf * f) for f, n in zip(mesh.fractions, mesh.degrees)])
    return w, c * w


def transfer_guess(prev: CollocationSolution, prev_warm: dict | None, tr: Transcription, tf_new: float, shift: float,
                   cfg: PlannerConfig, x0, xf, blend: float = 0.0):
    """Initial point on a new mesh from a previous solution evaluated at t + shift (old clock): primal from its
    polynomials; duals (if available) as densities interpolated in time, so that the defect multipliers
    Lambda_i = w_i lambda(t_i) (LGR costate relation) and bound multipliers nu_i = c_i w_i mu(t_i) carry over
    (exactly on intervals the two meshes share)."""
    mesh = tr.mesh
    t_new = mesh.node_fractions() * tf_new + shift
    Xg, Ug = prev.evaluate(t_new)
    Ug = np.clip(Ug[:-1], cfg.input_lower, cfg.input_upper)
    if blend > 0:
        # fade the jump between the new initial state and the old trajectory out over `blend` s
        w = np.clip(1.0 - (t_new - t_new[0]) / blend, 0.0, 1.0)[:, None]
        Xg = Xg + w * (np.asarray(x0) - Xg[0])
    Xg[0], Xg[-1] = x0, xf
    z0 = tr.pack(Xg, Ug, tf_new)
    if prev_warm is None:
        return z0, None, None
    nco = prev.mesh.n_collocation
    t_old = prev.node_times[:-1]
    w_old, cw_old = _node_quadrature(prev.mesh, prev.tf)
    w_new, cw_new = _node_quadrature(mesh, tf_new)
    lam_g_prev = prev_warm["lam_g"]
    lam_g = lam_g_prev[:N_X * nco].reshape(nco, N_X) / w_old[:, None]
    lam_w = prev_warm["lam_x"][:10 * nco].reshape(nco, 10) / cw_old[:, None]
    tc = t_new[:-1]
    lam_g_new = np.column_stack([np.interp(tc, t_old, lam_g[:, j]) for j in range(N_X)]) * w_new[:, None]
    lam_w_new = np.column_stack([np.interp(tc, t_old, lam_w[:, j]) for j in range(10)]) * cw_new[:, None]
    lam_x = np.concatenate([lam_w_new.reshape(-1), prev_warm["lam_x"][10 * nco:10 * nco + N_X]]
                           + ([prev_warm["lam_x"][-1:]] if tr.free_tf and prev.mesh is not None else []))
    if lam_x.size != tr.n_vars:  # tf mode changed: no dual start
        return z0, None, None
    lam_g_out = [lam_g_new.reshape(-1)]
    if tr.tension:
        # tension multipliers are pointwise path-constraint multipliers, nu_i = c_i w_i mu(t_i) like the bound
        # multipliers; a previous solve without the constraint starts them at 0
        if lam_g_prev.size == N_X * nco + nco:
            dens = lam_g_prev[N_X * nco:] / cw_old
            lam_g_out.append(np.interp(tc, t_old, dens) * cw_new)
        else:
            lam_g_out.append(np.zeros(tr.nc))
    return z0, lam_x, np.concatenate(lam_g_out)


# ------------------------------------------------------------------------------------- planner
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
        try:
            x0 = cfg.initial_state() if x0 is None else np.asarray(_state("initial state", x0))
        except PlannerConfigError as exc:
            return _failure(cfg, str(exc), t0=t0)
        xf = cfg.final_state()
        tf_fixed = cfg.tf_s if tf is None else float(tf)
        if not math.isfinite(tf_fixed) or tf_fixed <= 0:
            return _failure(cfg, f"final time tf={tf_fixed} s must be finite and > 0", t0=t0)
        reason = check_boundary_conditions(cfg, x0, xf, None if cfg.free_tf else tf_fixed)
        if reason:
            return _failure(cfg, "infeasible request: " + reason, t0=t0)

        warm_ok = warm is not None and warm.ok and warm.warm_data is not None and warm.solution is not None
        if warm_ok:
            # keep the previous mesh in absolute time: drop what lies before t_offset
            horizon = warm.tf if cfg.free_tf else tf_fixed + t_offset
            mesh = warm.mesh.cut(min(max(t_offset / horizon, 0.0), 0.999)) if t_offset > 0 else warm.mesh
        else:
            mesh = cfg.initial_mesh()
        history, iterations = [], 0
        deadline = t0 + cfg.max_wall_time_s
        result = None
        prev_sol, prev_warm = (warm.solution, warm.warm_data) if warm_ok else (None, None)
        # a replan expects its first mesh to do: solve it tightly; refinement steps are solved loosely and the
        # accepted mesh is then polished to ipopt_tol from the loose solution (primal and dual)
        polishing = warm_ok or cfg.refine_ipopt_tol <= cfg.ipopt_tol
        it, first_solve = 0, True
        while True:
            tr = SOLVER_CACHE.get(mesh, cfg.model, cfg.free_tf, cfg.solver_key(), cfg.tension_constrained)
            lbx, ubx = nlp_bounds(tr, cfg, x0, xf)
            par = nlp_parameters(cfg, tf_fixed)
            lbg, ubg = tr.constraint_bounds(cfg.min_tether_tension_N)
            args = {"lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg, "p": par}
            use_warm_solver = False
            if prev_sol is not None:
                # previous solution (shifted by t_offset on the first solve of a replan) on the new nodes
                shift = t_offset if (warm_ok and first_solve) else 0.0
                tfg = tf_fixed if not cfg.free_tf else max(prev_sol.tf - shift, 1e-3)
                z0, lam_x0, lam_g0 = transfer_guess(prev_sol, prev_warm, tr, tfg, shift, cfg, x0, xf,
                                                    cfg.replan_blend_s if shift > 0 else 0.0)
                args["x0"] = np.clip(z0, lbx, ubx)
                if lam_x0 is not None and cfg.warm_start_duals:
                    args["lam_x0"], args["lam_g0"] = lam_x0, lam_g0
                    use_warm_solver = True
            else:
                tf_guess = tf_fixed if not cfg.free_tf else cfg.tf_s
                tn = mesh.node_fractions() * tf_guess
                Xg, Ug = initial_guess(cfg, x0, xf, tf_guess, tn)
                args["x0"] = np.clip(tr.pack(Xg, Ug[:-1], tf_guess), lbx, ubx)
            # intermediate meshes are solved to a looser tolerance; the accepted mesh is polished below
            tol, push = (None if polishing else cfg.refine_ipopt_tol), 1e-5
            if warm_ok and first_solve:  # measured best: a replan tolerates larger pushes off the bounds
                tol, push = cfg.replan_ipopt_tol, 1e-4
            solver = tr.solver(warm=use_warm_solver, tol=tol, push=push)
            first_solve = False
            out = solver(**args)
            stats = solver.stats()
            iterations += int(stats.get("iter_count", 0))
            ipopt_status = str(stats.get("return_status", "unknown"))
            z = np.asarray(out["x"]).reshape(-1)
            X, U, tf_sol = tr.unpack(z, tf_fixed)
            fuel, reg, _ = (float(v) for v in tr.cost_terms(z, par))
            sol = CollocationSolution(mesh, tf_sol, X, U)
            entry = {"iteration": it, "intervals": mesh.n_intervals, "nodes": mesh.n_collocation + 1,
                     "degrees": list(mesh.degrees), "fractions": list(mesh.fractions), "ipopt_status": ipopt_status,
                     "ipopt_iterations": int(stats.get("iter_count", 0)), "cost": fuel, "tf": tf_sol,
                     "warm_start": use_warm_solver, "polish": polishing, "build_time_s": tr.build_time_s,
                     "solve_time_s": float(stats.get("t_wall_total", float("nan")))}
            if ipopt_status not in SUCCESS_STATUSES:
                entry["max_error"] = float("nan")
                history.append(entry)
                self._report(entry)
                why = _IPOPT_REASONS.get(ipopt_status, "IPOPT did not converge")
                return _failure(cfg, f"{why} (IPOPT status {ipopt_status}, mesh iteration {it})", ipopt_status,
                                t0, history, iterations)
            errors = sol.interval_errors(tr.f, cfg.params.vector(), relative_error_scale(sol))
            max_err = float(np.max(errors))
            entry["max_error"] = max_err
            history.append(entry)
            self._report(entry)
            warm_data = {"mesh": mesh, "z": z, "lam_x": np.asarray(out["lam_x"]).reshape(-1),
                         "lam_g": np.asarray(out["lam_g"]).reshape(-1)}
            result = (sol, fuel, reg, float(out["f"]) * cfg.cost_scale, ipopt_status, max_err, warm_data, errors)
            prev_sol, prev_warm = sol, warm_data
            accept = cfg.mesh_tolerance * (cfg.replan_tolerance_factor if warm_ok and it == 0 else 1.0)
            stop = max_err <= accept or it >= cfg.max_refinements or time.perf_counter() > deadline
            if not stop:
                try:
                    mesh = refine_mesh(mesh, errors, cfg.mesh_tolerance, cfg.degree_min, cfg.degree_max,
                                       cfg.max_intervals, cfg.refine_safety)
                    it += 1
                    polishing = cfg.refine_ipopt_tol <= cfg.ipopt_tol
                    continue
                except PlannerConfigError as exc:
                    history[-1]["note"] = str(exc)
            if polishing:
                break
            polishing = True  # same mesh once more, tight tolerance
        sol, fuel, reg, objective, ipopt_status, max_err, warm_data, errors = result
        converged = max_err <= cfg.mesh_tolerance * (cfg.replan_tolerance_factor if warm_ok and it == 0 else 1.0)
        violation = self._verify(sol, x0, xf)
        t_total = time.perf_counter() - t0
        if violation > 1e-5:
            return _failure(cfg, f"solution violates bounds or boundary conditions by {violation:.3g} (scaled) "
                                 f"although IPOPT reported {ipopt_status}", ipopt_status, t0, history, iterations)
        reason = "" if converged else (f"mesh error {max_err:.3g} above tolerance {cfg.mesh_tolerance:.3g} after "
                                       f"{len(history) - 1} refinement(s) (limit or wall time reached)")
        info = {"model": cfg.model, "status": "success", "cost": fuel, "objective": objective,
                "regularization": reg, "tf": sol.tf, "iterations": iterations, "solve_time_s": t_total,
                "mesh_intervals": sol.mesh.n_intervals, "mesh_nodes": sol.mesh.n_collocation + 1,
                "error_estimate": max_err, "mesh_converged": converged, "ipopt_status": ipopt_status,
                "free_tf": cfg.free_tf, "deploy_reg_weight": cfg.deploy_reg_weight}
        if cfg.tension_constrained:  # (only then: the default plan's info stays as it was)
            info.update({"min_tether_tension_N": cfg.min_tether_tension_N,
                         "tension_min_at_nodes_N": float(np.min(node_tensions(sol, cfg)))})
        t_nodes = sol.node_times
        U_nodes = np.vstack([sol.U, np.clip(sol.final_control(), cfg.input_lower, cfg.input_upper)])
        traj = _trajectory(t_nodes, sol.X, U_nodes, cfg, info)
        return PlanResult("success", reason, ipopt_status, cfg.model, fuel, objective, reg, sol.tf, iterations,
                          t_total, sol.mesh, history, max_err, converged, traj, sol, cfg, warm_data, violation)

    def replan(self, x0, t_offset: float, previous: PlanResult) -> PlanResult:
        """Replan from state x0 reached at time t_offset of `previous` (same capture time when tf is fixed)."""
        tf = None
        if not self.config.free_tf:
            tf = (previous.tf if previous is not None and previous.ok else self.config.tf_s) - float(t_offset)
        return self.plan(x0, tf=tf, warm=previous, t_offset=float(t_offset))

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

    def _report(self, entry: dict):
        if self.progress is not None:
            self.progress(entry)


def plan(config: PlannerConfig | None = None, **kwargs) -> PlanResult:
    """One-shot convenience: Planner(config).plan(**kwargs)."""
    return Planner(config).plan(**kwargs)
