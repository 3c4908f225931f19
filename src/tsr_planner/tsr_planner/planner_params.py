"""The planner node's parameter table and its converter, ROS-free: the node declares `PARAMS`; the runner,
the campaign and the core loop check values against it (`check`) and build the same `PlannerConfig`
(`config_from_values`)."""
from __future__ import annotations

import math

from tsr_msgs_py.params import ParameterRefused, ParamSpec, check_values
from tsr_msgs_py.params import defaults as spec_defaults
from tsr_plant.model import ModelError
from tsr_plant.physical_params import PHYSICAL_PARAMS, model_params

from . import receding
from .problem import DEFAULT_TF_S, PlannerConfig, PlannerConfigError

def _float(name, default, lo, hi, text):
    return ParamSpec(name, float(default), text, (float(lo), float(hi)))


def _int(name, default, lo, hi, text):
    return ParamSpec(name, int(default), text, (int(lo), int(hi)))


def _other(name, default, text):
    return ParamSpec(name, default, text)


_D = PlannerConfig()
PARAMS = [
    # what the planner believes about the robot, tether and orbit: tsr_plant.physical_params (one table)
    *PHYSICAL_PARAMS,
    _other("scenario", "chapter", "scenario of the boundary conditions (only 'chapter', section 5.3)"),
    _other("model", _D.model, "model variant: coupled | chapter | rod"),
    _other("cost", _D.cost, "objective: energy (int 1/2 sum F^2 dt, the chapter's eq. 5.31) | fuel (int sum |F| dt, "
           "propellant; |F| smoothed over fuel_smoothing_N)"),
    _other("initial_deviation", False, "plan service starts from the chapter's deviated state (l0+0.1 m, th0+5 deg)"),
    _float("deploy_accel_min", _D.deploy_accel_min, -1.0, 1.0, "lower deploy acceleration bound [m/s^2]"),
    _float("deploy_accel_max", _D.deploy_accel_max, -1.0, 1.0, "upper deploy acceleration bound [m/s^2]"),
    _float("thrust_max", _D.thrust_max, 1e-4, 1.0, "bound on |F_Bx|, |F_Bz|, |F_M| [N]"),
    _float("phi_max_deg", math.degrees(_D.phi_max), 1e-3, 45.0, "attitude bound |phi| <= phi_max_deg [deg]"),
    _other("free_tf", _D.free_tf, "free final time with cost time_weight per second (else fixed tf_s)"),
    _float("tf_s", DEFAULT_TF_S, 1.0, 5000.0, "fixed final time of the plan service [s] (free tf: initial guess)"),
    _float("time_weight", _D.time_weight, 0.0, 100.0, "free tf: cost per second of flight [N^2]"),
    _float("deploy_reg_weight", _D.deploy_reg_weight, 0.0, 100.0, "regularization eps of int l_ddot0^2 dt"),
    _int("mesh_intervals", _D.mesh_intervals, 1, 200, "initial mesh: number of intervals"),
    _int("mesh_degree", _D.mesh_degree, 2, 20, "initial mesh: LGR degree per interval"),
    _int("degree_max", _D.degree_max, 2, 20, "refinement: max degree before an interval is split"),
    _float("mesh_tolerance", _D.mesh_tolerance, 1e-9, 0.1, "refinement stops when max relative error <= this"),
    _int("max_refinements", _D.max_refinements, 0, 50, "max mesh refinement iterations"),
    _float("max_wall_time_s", _D.max_wall_time_s, 0.05, 600.0,
           "wall-time limit per solve [s] (cost fuel: ~120 s needed)"),
    _float("min_tether_tension_N", -1.0, -1.0, 10.0, "keep the tether taut: tension at C >= this [N] at every "
           "collocation point; -1 (any negative value): no tension constraint"),
    _other("transcription", _D.transcription, "lgr: LGR collocation with hp refinement (accuracy reference) | zoh: "
           "controls held over each control period as the controller applies them (docs/planner.md)"),
    _int("zoh_substeps", _D.zoh_substeps, 1, 64, "zoh: RK4 steps of the plan's model per control period"),
    _float("trajectory_dt_s", 1.0, 0.0, 60.0, "resampling step of the published trajectory [s] (0: nodes)"),
]
_CONFIG_KEYS = ("model", "cost", "deploy_accel_min", "deploy_accel_max", "thrust_max", "free_tf", "tf_s", "time_weight",
                "deploy_reg_weight", "mesh_intervals", "mesh_degree", "degree_max", "mesh_tolerance",
                "max_refinements", "max_wall_time_s", "transcription", "zoh_substeps")

# periodic replanning (receding horizon, tsr_planner.receding): declared with the rest, not part of PlannerConfig
RECEDING_PARAMETERS = [
    _float("replan_period_s", 0.0, 0.0, 5000.0, "replan every this many seconds of simulated time from the latest "
           "/tsr/state, to the same capture time (0: off)"),
    _float("replan_latency_s", 0.0, 0.0, 5000.0, "a replan triggered at t applies from t + this (compute delay; must "
           "be < replan_period_s) [s]"),
    _float("replan_min_horizon_s", receding.DEFAULT_MIN_HORIZON_S, 1e-3, 5000.0, "no replan whose remaining horizon "
           "t_f - (t + latency) is below this; replanning ends at the first such trigger [s]"),
    _int("replan_fail_index", 0, 0, 1000000, "fault injection: the k-th periodic replan fails without solving "
         "(0: none)"),
    _float("replan_delay_s", 0.0, 0.0, 3600.0, "fault injection: wall time added to every periodic replan before "
           "it is published [s]"),
]
PARAMS.extend(RECEDING_PARAMETERS)


def defaults() -> dict:
    """Every planner parameter's default."""
    return spec_defaults(PARAMS)


def check(values: dict) -> dict:
    """`values` (a subset of the table) checked by the table's rules, coerced; PlannerConfigError naming it."""
    try:
        return check_values(PARAMS, values, "planner parameter")
    except ParameterRefused as exc:
        raise PlannerConfigError(str(exc)) from None


def config_from_values(values: dict) -> PlannerConfig:
    """PlannerConfig from node parameter values (missing names: the defaults; each value checked by the
    table); raises PlannerConfigError with the reason."""
    values = check(values)
    if values.get("scenario", "chapter") != "chapter":
        raise PlannerConfigError(f"scenario={values['scenario']!r}: only 'chapter' is available")
    kwargs = {k: values[k] for k in _CONFIG_KEYS if k in values}
    tension = values.get("min_tether_tension_N", -1.0)
    if tension is not None and not (isinstance(tension, (int, float)) and float(tension) < 0):
        kwargs["min_tether_tension_N"] = tension  # validated by PlannerConfig (non-finite is rejected)
    try:
        kwargs["params"] = model_params(values)
    except ModelError as exc:
        raise PlannerConfigError(str(exc)) from None
    phi = math.radians(float(values.get("phi_max_deg", math.degrees(_D.phi_max))))
    kwargs.update(phi_min=-phi, phi_max=phi)
    if kwargs.get("degree_max", _D.degree_max) < kwargs.get("mesh_degree", _D.mesh_degree):
        raise PlannerConfigError("degree_max must be >= mesh_degree")
    try:
        return PlannerConfig(**kwargs)
    except ModelError as exc:
        raise PlannerConfigError(str(exc)) from None
