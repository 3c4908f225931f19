"""The plant node's parameter table and its converter, ROS-free: the plant node declares `PARAMS`; the runner,
the campaign and the core loop check values against the same table (`check`) and build the same `PlantConfig`
(`config_from_values`). Every rule (name, unit, range, default) is written here once."""
from __future__ import annotations

import math

import numpy as np

from tsr_msgs_py.params import ParamSpec, ParameterRefused, check_choices, check_values
from tsr_msgs_py.params import defaults as spec_defaults

from . import actuators, model, scenario
from .beads import TetherConfig
from .integrator import INTEGRATORS
from .plant_core import LOCKSTEP_TIMEOUT_ACTIONS, PLANT_VARIANTS, TIMING_MODES, PlantConfig
from .physical_params import PHYSICAL_PARAMS, model_params
from .sensors import MAX_LATENCY_PERIODS, SensorConfig

_P = model.Params()
PARAMS = [
    ParamSpec("model_variant", "coupled", "dynamics model the plant integrates (beads: lumped-mass string tether)",
              choices=PLANT_VARIANTS),
    *PHYSICAL_PARAMS,  # one table for every node (tsr_plant.physical_params, config/physical.yaml)
    ParamSpec("control_period_s", scenario.CONTROL_PERIOD_S, "control period: state published and input held this long "
              "[s]", scenario.CONTROL_PERIOD_RANGE_S),
    ParamSpec("substeps", 10, "integrator sub-steps per control period", (1, 10000)),
    ParamSpec("integrator", "rk4", "rk4 (fixed step) or cvodes (adaptive, tol 1e-10)", choices=INTEGRATORS),
    ParamSpec("timing_mode", "lockstep", "lockstep: step when the command for the current time arrives; "
              "free: step on a wall timer", choices=TIMING_MODES),
    ParamSpec("real_time_factor", 1.0, "free mode speed: simulated s per wall s; 0 = as fast as possible", (0.0, 1e6)),
    ParamSpec("hold_command_periods", 10, "lockstep, action hold: periods the last valid command is held when none "
              "(or only rejected ones) arrives; "
              "after that the thrusters are switched off and the deploy acceleration is 0", (0, 1000000)),
    ParamSpec("lockstep_timeout_s", 60.0, "lockstep: wall time without the awaited command before "
              "lockstep_timeout_action is taken [s]", (1e-3, 86400.0)),
    ParamSpec("lockstep_timeout_action", "fail", "lockstep: fail (the run ends 'stalled' with the reason; the "
              "default: the plant never advances without its command) or hold (fault injection: step with the "
              "held command; the result then depends on the machine's load)", choices=LOCKSTEP_TIMEOUT_ACTIONS),
    ParamSpec("end_time_s", 300.0, "simulated end time; 0 = run until stopped [s]", (0.0, 1e7)),
    ParamSpec("autostart", True, "start stepping at once; if false, wait for the start service"),
    ParamSpec("initial_length_m", scenario.INITIAL_LENGTH_M, "initial deployed length l [m]", (1e-3, 1e6)),
    ParamSpec("initial_deploy_rate_mps", scenario.INITIAL_DEPLOY_RATE_MPS, "initial deploy rate l_dot [m/s]",
              (-100.0, 100.0)),
    ParamSpec("initial_theta_rad", 0.0, "initial tether angle theta [rad]", (-math.pi, math.pi)),
    ParamSpec("initial_phi_rad", 0.0, "initial attitude phi [rad]", (-math.pi, math.pi)),
    ParamSpec("apply_deviation", False, "add the chapter's initial deviations to l and theta"),
    ParamSpec("deviation_length_m", scenario.DEVIATION_LENGTH_M, "initial length deviation [m]", (-1e3, 1e3)),
    ParamSpec("deviation_angle_deg", math.degrees(scenario.DEVIATION_ANGLE_RAD), "initial theta deviation [deg]",
              scenario.DEVIATION_ANGLE_RANGE_DEG),
    ParamSpec("deploy_accel_min", scenario.PLANT_LIMITS.deploy_accel_min, "deploy acceleration lower limit [m/s^2]",
              (-100.0, 100.0)),
    ParamSpec("deploy_accel_max", scenario.PLANT_LIMITS.deploy_accel_max, "deploy acceleration upper limit [m/s^2]",
              (-100.0, 100.0)),
    ParamSpec("thrust_max", scenario.PLANT_LIMITS.thrust_max, "thrust limit |F_Bx|, |F_Bz|, |F_M| [N]", (1e-6, 1e3)),
    ParamSpec("publish_visualization", True, "publish robot pose and tether marker for Foxglove / RViz"),
    ParamSpec("visualization_period_s", 0.0, "simulated time between pose/marker messages; 0 = every control period "
              "[s]", (0.0, 1e6)),
    ParamSpec("diagnostics_period_s", 1.0, "simulated time between periodic diagnostics [s]", (1e-3, 1e6)),
    ParamSpec("publish_navigation", True, "publish the navigation and deployer readings (/tsr/nav/odometry, "
              "/tsr/deployer/state) every period, before the state (what an own-guidance controller answers "
              "from); false: only while someone subscribes (a chapter run's recorder)"),
]
_T = TetherConfig()
# lumped-mass tether (model_variant: beads); docs/truth_plant.md
PARAMS += [
    ParamSpec("n_beads", _T.n_beads, "beads: number of beads on the reference length", (1, 200)),
    ParamSpec("tether_reference_length_m", _T.reference_length_m,
              "beads: length carrying n_beads beads; nominal segment = reference / (n_beads + 1) [m]", (1e-3, 1e7)),
    ParamSpec("tether_substeps", _T.substeps, "beads: integration steps per control period", (1, 10000)),
]
# sensors between plant and controller (any variant): /tsr/state is a measurement, /tsr/truth/state the truth
PARAMS += [
    ParamSpec("sensor_noise_std", [0.0] * 6, "1-sigma white noise on [l, l_dot, theta, theta_dot, phi, phi_dot] "
              "(m, m/s, rad, rad/s, rad, rad/s), >= 0"),
    ParamSpec("sensor_bias", [0.0] * 6, "constant bias on [l, l_dot, theta, theta_dot, phi, phi_dot]"),
    ParamSpec("sensor_latency_periods", 0, "measurement latency in whole control periods",
              (0, MAX_LATENCY_PERIODS)),
    ParamSpec("sensor_seed", 0, "seed of the sensor noise (PCG64): same seed, same noise", (0, 2**31 - 1)),
]
# relative-navigation and deployer sensor (tsr_plant.navigation; seeded by sensor_seed), read by the approaches
# that declare needs_navigation (tsr_sil.core_loop.PeriodInputs); ideal by default
PARAMS += [
    ParamSpec("nav_noise_std", [0.0] * 6, "navigation: 1-sigma white noise on [x_C, z_C, vx_C, vz_C, phi, phi_dot] "
              "(m, m, m/s, m/s, rad, rad/s), >= 0"),
    ParamSpec("nav_bias", [0.0] * 6, "navigation: constant bias on [x_C, z_C, vx_C, vz_C, phi, phi_dot]"),
    ParamSpec("nav_latency_periods", 0, "navigation: latency in whole control periods", (0, MAX_LATENCY_PERIODS)),
    ParamSpec("deployer_noise_std", [0.0] * 3, "deployer: 1-sigma white noise on [l0, l0_dot, tension_P] "
              "(m, m/s, N), >= 0"),
    ParamSpec("deployer_bias", [0.0] * 3, "deployer: constant bias on [l0, l0_dot, tension_P]"),
    ParamSpec("deployer_latency_periods", 0, "deployer: latency in whole control periods", (0, MAX_LATENCY_PERIODS)),
]
# actuator errors, faults and command drops (tsr_plant.actuators; docs/campaign.md); all nominal by default
PARAMS += [*actuators.PARAMS, *actuators.INITIAL_RATE_PARAMS]


def tether_config_from_values(v: dict) -> TetherConfig:
    return TetherConfig(EA_N=v["tether_EA_N"], alpha_s=v["tether_damping_s"], n_beads=v["n_beads"],
                        reference_length_m=v["tether_reference_length_m"], substeps=v["tether_substeps"])


def sensor_config_from_values(v: dict) -> SensorConfig:
    """Validated sensor model from parameter values; raises ModelError with the reason."""
    return SensorConfig(noise_std=tuple(v["sensor_noise_std"]), bias=tuple(v["sensor_bias"]),
                        latency_periods=v["sensor_latency_periods"], seed=v["sensor_seed"])


def nav_sensor_config_from_values(v: dict):
    """Validated relative-navigation + deployer sensor model (tsr_plant.navigation.NavSensorConfig)."""
    from .navigation import NavSensorConfig
    return NavSensorConfig(nav_noise_std=tuple(v["nav_noise_std"]), nav_bias=tuple(v["nav_bias"]),
                           nav_latency_periods=v["nav_latency_periods"],
                           deployer_noise_std=tuple(v["deployer_noise_std"]), deployer_bias=tuple(v["deployer_bias"]),
                           deployer_latency_periods=v["deployer_latency_periods"], seed=v["sensor_seed"])


def defaults() -> dict:
    """Every plant parameter's default (fresh lists)."""
    return spec_defaults(PARAMS)


def check(values: dict) -> dict:
    """`values` (a subset of the table) checked by the table's rules, coerced; ModelError naming the reason."""
    try:
        return check_values(PARAMS, values, "plant parameter")
    except ParameterRefused as exc:
        raise model.ModelError(str(exc)) from None


def config_from_values(v: dict) -> PlantConfig:
    """Build (and so validate: every value by the table's rules, then across values) a PlantConfig from a full
    set of parameter values; raises ModelError with the reason."""
    v = check(v)
    reason = check_choices(PARAMS, v)
    if reason:
        raise model.ModelError(reason)
    params = model_params(v)
    x0 = np.array([v["initial_length_m"], v["initial_deploy_rate_mps"], v["initial_theta_rad"],
                   v.get("initial_theta_rate_radps", 0.0), v["initial_phi_rad"], v.get("initial_phi_rate_radps", 0.0)])
    if not v["initial_length_m"] + v["deviation_length_m"] > 0:  # whether applied or not: one rule everywhere
        raise model.ModelError(f"deviation_length_m={v['deviation_length_m']!r}: initial_length_m + "
                               "deviation_length_m must be > 0")
    if v["apply_deviation"]:
        x0[0] += v["deviation_length_m"]
        x0[2] += math.radians(v["deviation_angle_deg"])
    limits = scenario.InputLimits(v["deploy_accel_min"], v["deploy_accel_max"], v["thrust_max"])
    sensor_config_from_values(v)  # validate the sensor parameters with the rest
    nav_sensor_config_from_values(v)
    return PlantConfig(variant=v["model_variant"], params=params, control_period_s=v["control_period_s"],
                       substeps=int(v["substeps"]), integrator=v["integrator"], limits=limits,
                       initial_state=tuple(x0), end_time_s=v["end_time_s"], timing_mode=v["timing_mode"],
                       real_time_factor=v["real_time_factor"], lockstep_timeout_s=v["lockstep_timeout_s"],
                       lockstep_timeout_action=v["lockstep_timeout_action"],
                       tether=tether_config_from_values(v))
