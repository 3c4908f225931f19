"""The approach OCP of the tethered space robot (chapter section 5.2): configuration, boundary checks, cost.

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
(STATE_SCALE, INPUT_SCALE). hp mesh refinement (Patterson, Hager & Rao 2015, as in GPOPS-II): see mesh.py.

This module holds the problem (what is solved); mesh.py the mesh and its refinement, solution.py the collocation
solution, guesses.py the initial points, planner.py the solver cache and the refinement loop (how it is solved).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from tsr_plant import model as tsr_model
from tsr_plant import scenario

from . import models as planner_models
from .errors import PlannerConfigError
from .mesh import Mesh

N_X, N_U = 6, 4
# typical magnitudes: l ~ 1e3 m, l_dot ~ 10 m/s, theta ~ 1 rad, theta_dot ~ 1e-2 rad/s, phi, phi_dot ~ 1e-2
# variable scaling (STATE_SCALE, INPUT_SCALE, TF_SCALE) lives in transcription.py

# Chapter scenario default final time [s]; the choice is documented in README.md ("Final time").
DEFAULT_TF_S = 230.0

# the planner's behaviour before the speed options (docs/planner.md "Speed"): PlannerConfig.reference()
REFERENCE_SETTINGS = {"reuse_mesh": False, "refine_bound_push": 1e-5}
COST_KINDS = ("energy", "fuel")
TRANSCRIPTIONS = ("lgr", "zoh")
ZOH_SOLVERS = ("ipopt", "fatrop")
# The controller's control period: it holds each command this long (tsr_controller.controller_node's
# control_period_s default, tsr_plant's PlantConfig.control_period_s). The planner's one copy: the ZOH
# transcription's grid and accuracy.resimulate's hold. One constant for the whole project (tsr_plant.scenario).
CONTROL_PERIOD_S = scenario.CONTROL_PERIOD_S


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

    model: str = "coupled"  # "coupled" | "chapter" | "rod" (or a name from models.register)
    # "lgr": Legendre-Gauss-Radau collocation with hp refinement (the accuracy reference); "zoh": controls held over
    # each control period, as the controller applies them, state by RK4 inside the period (zoh.py, docs/planner.md)
    transcription: str = "lgr"
    control_period_s: float = CONTROL_PERIOD_S  # zoh: the hold [s]
    zoh_substeps: int = 2  # zoh: RK4 steps per control period
    zoh_fine_periods: int = 10  # zoh: the first periods (tether shortest, fastest dynamics) integrate with ...
    zoh_fine_substeps: int = 8  # ... this many RK4 steps (the integration error of 2 steps is there, 6e-4 -> 1e-7)
    zoh_tolerance: float = 1e-3  # zoh: largest accepted relative state error of one period's integration (step
    # doubling); 2 substeps: 5.9e-4, in the first period (l = 1 m), flown C miss 2e-5 m (docs/planner.md)
    zoh_solver: str = "ipopt"  # zoh: "ipopt" (MUMPS) or "fatrop" (stage-structured interior point)
    zoh_compile: bool = True  # zoh: compile the stage derivatives to C (codegen.py); false: casadi's interpreter
    # objective: "energy" = int 1/2 (F_Bx^2 + F_Bz^2 + F_M^2) dt (the chapter's eq. 5.31, default);
    # "fuel" = int (|F_Bx| + |F_Bz| + |F_M|) dt, |F| smoothed as sqrt(F^2 + delta^2) - delta, delta = fuel_smoothing_N
    cost: str = "energy"
    switch_resolution_s: float = 0.5  # fuel plans: intervals holding a thrust switch are split down to this [s]
    fuel_smoothing_N: float = 1.5e-3  # 1 % of thrust_max: smaller deltas stall IPOPT on the TSR (docs/planner.md)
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
    max_refinements: int | None = None  # None: 10 (energy), 20 (fuel: switches add steps)
    refine_safety: float = 0.1  # refinement aims at refine_safety * mesh_tolerance
    refine_ipopt_tol: float = 1e-8  # IPOPT tolerance on meshes before the last; if looser than ipopt_tol, the
    # accepted mesh is polished to ipopt_tol (measured: no gain here, so off by default)
    replan_blend_s: float = 30.0  # replan guess: the initial-state jump fades out over this time [s]
    replan_ipopt_tol: float = 1e-8  # IPOPT tolerance of a replan's first (warm) solve
    replan_tolerance_factor: float = 3.0  # a warm replan accepts its first mesh if error <= factor * mesh_tolerance
    max_intervals: int | None = None  # None: 120 (energy), 400 (fuel: its switches need h-refinement)
    # solver
    ipopt_tol: float = 1e-8
    max_iter: int = 1000
    max_wall_time_s: float | None = None  # lgr: per IPOPT call, and no new refinement starts after it in total;
    # None: 20 s (energy), 120 s (fuel: ~30 s on a quiet machine, docs/planner.md)
    cost_scale: float = 1e-2  # objective divided by this (typical J) for IPOPT
    warm_start_duals: bool = True  # replans and refinement steps start IPOPT from transferred multipliers
    # speed (docs/planner.md "Speed"); REFERENCE_SETTINGS restores the behaviour before these options
    reuse_mesh: bool = True  # a cold plan goes from the initial mesh straight to the last accepted mesh of the same
    # problem (planner.MESH_MEMORY), then refines as usual if needed
    refine_bound_push: float = 1e-4  # IPOPT warm-start bound pushes of refinement steps (was 1e-5)

    def __post_init__(self):
        if self.model not in planner_models.variants():
            raise PlannerConfigError(f"model={self.model!r}: choose one of {planner_models.variants()}")
        if self.cost not in COST_KINDS:
            raise PlannerConfigError(f"cost={self.cost!r}: choose one of {COST_KINDS}")
        if self.transcription not in TRANSCRIPTIONS:
            raise PlannerConfigError(f"transcription={self.transcription!r}: choose one of {TRANSCRIPTIONS}")
        if self.zoh_solver not in ZOH_SOLVERS:
            raise PlannerConfigError(f"zoh_solver={self.zoh_solver!r}: choose one of {ZOH_SOLVERS}")
        if not isinstance(self.params, tsr_model.Params):
            raise PlannerConfigError("params must be a tsr_plant.model.Params")
        object.__setattr__(self, "x0", _state("x0 (initial state)", self.x0))
        object.__setattr__(self, "xf", _state("xf (final state)", self.xf))
        if self.max_wall_time_s is None:
            object.__setattr__(self, "max_wall_time_s", 120.0 if self.cost == "fuel" else 20.0)
        for name in ("deploy_accel_min", "deploy_accel_max", "thrust_max", "phi_min", "phi_max",
                     "min_tether_length_m", "tf_s", "tf_min_s", "tf_max_s", "time_weight", "deploy_reg_weight",
                     "deploy_reg_ref", "mesh_grading", "refine_safety", "refine_ipopt_tol", "replan_ipopt_tol",
                     "replan_tolerance_factor", "replan_blend_s", "mesh_tolerance", "ipopt_tol", "max_wall_time_s",
                     "cost_scale", "refine_bound_push", "fuel_smoothing_N", "switch_resolution_s", "control_period_s",
                     "zoh_tolerance"):
            object.__setattr__(self, name, _finite(name, getattr(self, name)))
        if self.max_refinements is None:
            object.__setattr__(self, "max_refinements", 20 if self.cost == "fuel" else 10)
        if self.max_intervals is None:
            object.__setattr__(self, "max_intervals", 400 if self.cost == "fuel" else 120)
        for name in ("mesh_intervals", "mesh_degree", "degree_min", "degree_max", "max_refinements",
                     "max_intervals", "max_iter", "zoh_substeps", "zoh_fine_periods",
                     "zoh_fine_substeps"):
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
        if self.switch_resolution_s <= 0:
            raise PlannerConfigError(f"switch_resolution_s={self.switch_resolution_s} s must be > 0")
        if self.fuel_smoothing_N <= 0 or (self.cost == "fuel" and self.fuel_smoothing_N > 0.1 * self.thrust_max):
            raise PlannerConfigError(f"fuel_smoothing_N={self.fuel_smoothing_N} N must be in (0, 0.1 thrust_max]")
        if self.tension_constrained and not planner_models.is_tsr(self.model):
            raise PlannerConfigError(f"the tension constraint needs a tsr_plant model, not {self.model!r}")
        if not 0 < self.refine_bound_push < 0.5:
            raise PlannerConfigError(f"refine_bound_push={self.refine_bound_push} must be in (0, 0.5)")
        if not 1e-3 <= self.control_period_s <= 10.0:
            raise PlannerConfigError(f"control_period_s={self.control_period_s} s must be in [0.001, 10]")
        if not 0 < self.zoh_tolerance < 1:
            raise PlannerConfigError(f"zoh_tolerance={self.zoh_tolerance} must be in (0, 1)")
        if not 1 <= self.zoh_substeps <= 64 or not 1 <= self.zoh_fine_substeps <= 64:
            raise PlannerConfigError(f"zoh_substeps={self.zoh_substeps} and zoh_fine_substeps="
                                     f"{self.zoh_fine_substeps} must be in [1, 64]")
        if self.zoh_fine_periods < 0:
            raise PlannerConfigError(f"zoh_fine_periods={self.zoh_fine_periods} must be >= 0")
        if self.transcription == "zoh":
            if self.free_tf:
                raise PlannerConfigError("transcription zoh plans a fixed tf on the control grid: free_tf is lgr only")
            if self.min_tether_tension_N is not None:
                raise PlannerConfigError("the tension constraint (min_tether_tension_N) is lgr only")
            if self.tf_s / self.control_period_s > 100000:
                raise PlannerConfigError(f"tf_s / control_period_s = {self.tf_s / self.control_period_s:.0f} "
                                         "periods: at most 100000")
        for name in ("free_tf", "warm_start_duals", "reuse_mesh", "zoh_compile"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise PlannerConfigError(f"{name}={getattr(self, name)!r} must be true or false")
            object.__setattr__(self, name, bool(getattr(self, name)))

    @classmethod
    def reference(cls, **changes) -> "PlannerConfig":
        """The settings of the reference plans (before the speed options): every mesh refined step by step."""
        return cls(**{**REFERENCE_SETTINGS, **changes})

    def problem_key(self, tf: float) -> tuple:
        """What determines the accepted mesh of a cold plan (everything but x0 and the speed options)."""
        skip = {"x0", "reuse_mesh", "refine_bound_push", "max_wall_time_s"}  # (params: a frozen dataclass)
        if self.cost == "energy":  # settings of fuel plans only
            skip |= {"fuel_smoothing_N", "switch_resolution_s"}
        return tuple((f.name, getattr(self, f.name)) for f in dataclasses.fields(self) if f.name not in skip) + (
            ("tf", round(float(tf), 9)),)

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
    def cost_key(self) -> tuple:
        """The objective as built into the NLP: ("energy",) or ("fuel", delta)."""
        return ("energy",) if self.cost == "energy" else ("fuel", self.fuel_smoothing_N)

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
    if not planner_models.is_tsr(cfg.model):
        return None  # the tether kinematics below hold for the tsr_plant models only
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


# ------------------------------------------------------------------------ NLP parameters and bounds
def nlp_parameters(cfg: PlannerConfig, tf_fixed: float) -> np.ndarray:
    """NLP parameter vector (see transcription.py)."""
    time_weight = cfg.time_weight if cfg.free_tf else 0.0
    return np.concatenate([cfg.params.vector(), [tf_fixed, time_weight, cfg.deploy_reg_weight,
                                                 cfg.deploy_reg_ref, 1.0 / cfg.cost_scale]])


def nlp_bounds(tr, cfg: PlannerConfig, x0, xf):
    """Variable bounds of the transcription `tr` (bounds and boundary conditions)."""
    return tr.bounds(cfg.state_lower, cfg.state_upper, cfg.input_lower, cfg.input_upper, x0, xf,
                     (cfg.tf_min_s, cfg.tf_max_s) if tr.free_tf else None)

