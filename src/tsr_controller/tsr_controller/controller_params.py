"""The controller node's parameter table and its converter, ROS-free: the node declares `PARAMS`; the runner,
the campaign and the core loop check values against it (`check`) and build the same law
(`controller_from_values`)."""
from __future__ import annotations

from tsr_msgs_py.params import ParamSpec, check_choices, check_values
from tsr_msgs_py.params import defaults as spec_defaults
from tsr_planner import receding
from tsr_plant import scenario
from tsr_plant.physical_params import PHYSICAL_PARAMS, model_params

from .control_law import CONSTANT_GAINS, MODES, SCHEDULED_GAINS, SCHEDULES, Gains, TrackingController

_S, _C = SCHEDULED_GAINS, CONSTANT_GAINS
# the decision the node runs: the chapter's tracking law on /tsr/trajectory, or an approach with its own guidance
# closed through the navigation and deployer readings (tsr_controller.approach.navigation)
APPROACH_CHOICES = ("chapter", "tether-aware", "free-flyer")
PARAMS = [
    ParamSpec("approach", "chapter", "chapter (tracks /tsr/trajectory with the chapter's law) | tether-aware | "
              "free-flyer (own guidance from /tsr/nav/odometry and /tsr/deployer/state, the line force estimated; "
              "no trajectory needed)", choices=APPROACH_CHOICES),
    ParamSpec("approach_tf_s", 230.0, "capture time t_f of the tether-aware / free-flyer guidance [s]", (1.0, 1e5)),
    ParamSpec("mode", "coordinated", "coordinated (decoupled attitude) or traditional (separate loops)",
              choices=MODES),
    ParamSpec("gain_schedule", "scheduled", "theta gains: scheduled with m* l, or constant", choices=SCHEDULES),
    ParamSpec("k_pl", _S.k_pl, "tether length P gain [1/s^2]", (0.0, 1e3)),
    ParamSpec("k_dl", _S.k_dl, "tether length D gain [1/s]", (0.0, 1e3)),
    ParamSpec("k_pth_scheduled", _S.k_pth, "theta P gain per unit m* l (omega^2) [1/s^2]", (0.0, 1e3)),
    ParamSpec("k_dth_scheduled", _S.k_dth, "theta D gain per unit m* l (2 zeta omega) [1/s]", (0.0, 1e3)),
    ParamSpec("k_pth_constant", _C.k_pth, "theta P gain, constant schedule [N/rad]", (0.0, 1e6)),
    ParamSpec("k_dth_constant", _C.k_dth, "theta D gain, constant schedule [N s/rad]", (0.0, 1e6)),
    ParamSpec("k_pph", _S.k_pph, "attitude P gain [N/rad]", (0.0, 1e3)),
    ParamSpec("k_dph", _S.k_dph, "attitude D gain [N s/rad]", (0.0, 1e3)),
    *PHYSICAL_PARAMS,  # what the controller believes (schedule, decoupling); tsr_plant.physical_params
    ParamSpec("deploy_accel_min", scenario.PLANT_LIMITS.deploy_accel_min, "saturation [m/s^2]", (-100.0, 100.0)),
    ParamSpec("deploy_accel_max", scenario.PLANT_LIMITS.deploy_accel_max, "saturation [m/s^2]", (-100.0, 100.0)),
    ParamSpec("thrust_max", scenario.PLANT_LIMITS.thrust_max, "saturation |F| [N]", (1e-6, 1e3)),
    ParamSpec("control_period_s", scenario.CONTROL_PERIOD_S, "period the command is held; u* is taken at its midpoint "
              "[s]", scenario.CONTROL_PERIOD_RANGE_S),
    ParamSpec("safe_deploy_accel", 0.0, "deploy acceleration of the safe command [m/s^2]", (-1.0, 1.0)),
    ParamSpec("stale_timeout_s", 2.0, "wall time without a state before it counts as stale [s]", (1e-3, 3600.0)),
    ParamSpec("diagnostics_period_s", 5.0, "simulated time between periodic diagnostics [s]", (1e-3, 1e6)),
    # periodic replanning (docs/replanning.md): the planner's trigger rule, evaluated here to know which trajectory
    # versions to expect; the same values as the planner's parameters of the same names
    ParamSpec("replan_period_s", 0.0, "the planner replans every this many seconds of simulated time (0: off; "
              "trajectories then simply replace each other)", (0.0, 5000.0)),
    ParamSpec("replan_latency_s", 0.0, "a replan triggered at t applies from t + this [s]", (0.0, 5000.0)),
    ParamSpec("replan_min_horizon_s", receding.DEFAULT_MIN_HORIZON_S, "replanning ends when t_f - (t + latency) "
              "is below this [s]", (1e-3, 5000.0)),
    ParamSpec("replan_wait_s", 60.0, "wall time to defer the answer to a state at a version's start while the "
              "version is not there (then: late replan, the current version stays) [s]", (0.0, 3600.0)),
]


def defaults() -> dict:
    """Every controller parameter's default."""
    return spec_defaults(PARAMS)


def check(values: dict) -> dict:
    """`values` (a subset of the table) checked by the table's rules, coerced; ValueError naming the reason."""
    return check_values(PARAMS, values, "controller parameter")  # ParameterRefused is a ValueError


def controller_from_values(v: dict) -> TrackingController:
    """The tracking law from a full set of parameter values (each checked by the table); ValueError with the
    reason."""
    v = check(v)
    reason = check_choices(PARAMS, v)
    if reason:
        raise ValueError(reason)
    replan_config(v)  # raises ValueError with the reason
    suffix = "scheduled" if v["gain_schedule"] == "scheduled" else "constant"
    gains = Gains(k_pl=v["k_pl"], k_dl=v["k_dl"], k_pth=v[f"k_pth_{suffix}"], k_dth=v[f"k_dth_{suffix}"],
                  k_pph=v["k_pph"], k_dph=v["k_dph"])
    params = model_params(v)
    limits = scenario.InputLimits(v["deploy_accel_min"], v["deploy_accel_max"], v["thrust_max"])
    return TrackingController(gains, v["gain_schedule"], v["mode"], params, limits)


def replan_config(v: dict) -> receding.ReplanConfig:
    return receding.ReplanConfig(v.get("replan_period_s", 0.0), v.get("replan_latency_s", 0.0),
                                 v.get("replan_min_horizon_s", receding.DEFAULT_MIN_HORIZON_S))
