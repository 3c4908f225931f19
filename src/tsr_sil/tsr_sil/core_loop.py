"""The fast core loop: plant, sensor, actuators, controller and planner cores stepped in lockstep by plain
Python, no ROS. The same objects the nodes wrap, configured from the same parameter tables:

  plant       tsr_plant.plant_params.config_from_values(plant-node parameter values) -> Plant
  sensor      tsr_plant.sensors.Sensor from sensor_noise_std, sensor_bias, sensor_latency_periods, sensor_seed
  actuators   tsr_plant.actuators (command drop, scale, misalignment, faults)
  controller  tsr_controller.controller_params.controller_from_values(...) -> tracking.Tracker (the node's own
              per-state decision)
  planner     tsr_planner.planner_params.config_from_values(...) -> Planner.plan(nominal x0) -> the trajectory the
              node publishes, passed through its wire form (Trajectory.from_msg(to_msg())) so times carry the
              same nanosecond rounding as in the ROS graph.

Lockstep order (what plant_node + controller_node do over /tsr/state and /tsr/command):
  y_0 = sensor(x_0) published at t_0 = 0; then per period k: the controller answers y_k stamped t_k; the plant
  accepts it (or, dropped, holds the last one), applies the actuator model, saturates, integrates to t_k+1 and
  publishes y_k+1 = sensor(x_k+1); it stops after the step that reaches end_time_s (the trajectory's t_f).
  An own-guidance approach (needs_navigation) also gets the navigation and deployer readings of period k (the
  plant node publishes them before y_k), the attitude as decoded from the wire (nav_views.angle_received).
With the same configuration and seeds the true-state stream is bit-identical to the ROS lockstep SIL
(tests/test_core_loop.py). Planning is done once per distinct nominal configuration and cached: the
planner never sees the dispersions (it plans from the scenario's nominal initial state, as on orbit).
"""
from __future__ import annotations

import dataclasses
import math
import os
import time
from pathlib import Path

import numpy as np

from tsr_plant import actuators as act_mod
from tsr_plant import model
from tsr_plant.sensors import Sensor

from tsr_controller.tracking import Tracker

from . import approaches
from .configs import LoopConfig, PlanSpec  # noqa: F401  (what the loop and the planner are told)
from .spec import RunSpec
from .summary import PlantReport, build as build_summary, reference_of


# --------------------------------------------------------------------------------------------- configuration

def default_plan_cache() -> Path:
    """TSR_PLAN_CACHE, else ~/.cache/tsr-sil/plans (plans keyed by PlanSpec.key)."""
    env = os.environ.get("TSR_PLAN_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "tsr-sil" / "plans"


def plant_defaults() -> dict:
    from tsr_plant import plant_params
    return plant_params.defaults()


def known_plant_parameters() -> set[str]:
    return set(plant_defaults())


def controller_defaults() -> dict:
    from tsr_controller import controller_params
    return controller_params.defaults()


def build_plant(values: dict, end_time_s: float):
    """(Plant, Sensor, Actuators) from plant-node parameter values (unknown names are an error)."""
    from tsr_plant import plant_params
    from tsr_plant.plant_core import Plant

    v = plant_defaults()
    v.update(plant_params.check(values))  # unknown names and values out of the table's rules: ModelError
    v["end_time_s"] = float(end_time_s)
    cfg = plant_params.config_from_values(v)  # the initial rates included, as the plant node does
    sensor = Sensor(plant_params.sensor_config_from_values(v))
    return Plant(cfg), sensor, act_mod.Actuators(act_mod.config_from_values(v))


def build_tracker(values: dict, trajectory) -> Tracker:
    from tsr_controller.controller_params import check, controller_from_values
    v = controller_defaults()
    v.update(check({k: val for k, val in values.items() if k != "use_sim_time"}))  # unknown names: ValueError
    tracker = Tracker(controller_from_values(v), v["control_period_s"], v["safe_deploy_accel"])
    if trajectory is not None:
        tracker.set_trajectory(trajectory)
    return tracker


# --------------------------------------------------------------------------------------------- planning
_PLAN_CACHE: dict[str, object] = {}


def wire_trajectory(traj):
    """The trajectory as a subscriber receives it (nanosecond-rounded times, rates from the message)."""
    from tsr_msgs_py.views import Trajectory
    return Trajectory.from_msg(traj.to_msg(), info=traj.info)


def plan(spec: PlanSpec = PlanSpec(), cache_dir: Path | None | bool = True):
    """The nominal trajectory (wire form) for a PlanSpec: planned once per spec and cached in memory and on
    disk as <cache_dir>/plan-<key>.npz (Trajectory.save, what `tsr-sil --plan` flies). cache_dir True: the
    default cache (default_plan_cache()); False/None: memory only."""
    from tsr_msgs_py.views import Trajectory, ValidationError

    key = spec.key()
    if key in _PLAN_CACHE:
        return _PLAN_CACHE[key]
    if cache_dir is True:
        cache_dir = default_plan_cache()
    path = Path(cache_dir) / f"plan-{key}.npz" if cache_dir else None
    traj = None
    if path is not None and path.exists():
        try:
            traj = wire_trajectory(Trajectory.load(path))
        except (ValidationError, OSError, ValueError):
            traj = None  # a damaged cache entry: plan again
    if traj is None:
        traj = plan_uncached(spec)
        if path is not None:
            try:
                path.parent.mkdir(parents=True, exist_ok=True)
                tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
                traj.save(tmp)
                os.replace(tmp, path)
            except OSError:
                pass  # a read-only cache is not an error
    _PLAN_CACHE[key] = traj
    return traj


def plan_uncached(spec: PlanSpec):
    """Plan as the planner node's plan service does, from the scenario's nominal initial state."""
    from tsr_planner import planner_params
    from tsr_planner.ocp import Planner
    from tsr_plant import scenario
    from tsr_msgs_py.views import Trajectory

    values = planner_params.defaults()
    values.update(spec.node_values())
    cfg = planner_params.config_from_values(values)
    result = Planner(cfg).plan(scenario.initial_state(deviation=False))
    if not result.ok:
        raise RuntimeError(f"planning failed: {result.reason}")
    dt = float(values["trajectory_dt_s"])
    traj = result.dense(dt, start_time=0.0) if dt > 0 else result.trajectory
    info = {k: v for k, v in result.summary().items() if isinstance(v, (str, int, float, bool)) or v is None}
    info["plan_key"] = spec.key()
    return wire_trajectory(Trajectory(traj.t, traj.x, traj.u, traj.xdot, info, 0.0))


# --------------------------------------------------------------------------------------------- the loop
@dataclasses.dataclass(frozen=True)
class PeriodInputs:
    """What a controller that declares `needs_navigation = True` receives each period instead of y alone: the
    sensors' outputs only (the plant's beads never pass through here).

    y: the polar measurement (as /tsr/state); nav, deployer: the relative-navigation and deployer readings
    delivered now (tsr_plant.navigation, stamped with their sample times); previous_command: the command the
    controller issued for the previous period (zeros at the first); line_force_C: a PERFECT load cell at C
    (x, z) [N], given only to a controller that also declares `needs_load_cell = True` (an idealization)."""

    t_ns: int
    y: tuple
    nav: object
    deployer: object
    previous_command: tuple
    line_force_C: tuple | None = None


def load_cell_C(plant) -> tuple[float, float]:
    """The perfect load cell at C (truth): the line's force on the robot at C (x, z) [N]; zero without beads'
    line segment (straight-tether plants: the tension along C -> P)."""
    from tsr_plant.navigation import line_force_at_C

    if plant.beads is not None:
        f = line_force_at_C(plant.beads)
        return float(f[0]), float(f[1])
    r_c = model.point_C(plant.x)
    tension = float(plant.tether_state()["tension_C_N"])
    d = -r_c / float(np.linalg.norm(r_c))
    return tension * float(d[0]), tension * float(d[1])


@dataclasses.dataclass
class LoopResult:
    status: str  # ok | diverged | failed
    reason: str
    t: np.ndarray  # (N+1,) state times [s]
    x: np.ndarray  # (N+1, 6) true states
    y: np.ndarray  # (N+1, 6) what the controller received (sensor output)
    applied: np.ndarray  # (N, 4) effective input over each period (after actuators and plant saturation)
    commanded: np.ndarray  # (N, 4) command the plant held over each period (after drops)
    x_ref: np.ndarray  # (N+1, 6) x*(t_k) (nan where the controller had no reference)
    modes: dict
    plant_stats: dict
    wall_s: float
    cpu_s: float = math.nan  # process CPU time of the run (less sensitive to a shared machine than wall_s)
    plant_report: object = None  # summary.PlantReport: the plant's running statistics at the end
    versions: dict = dataclasses.field(default_factory=dict)  # start stamp [ns] -> trajectory version flown
    config: LoopConfig | None = None


class Replanner:
    """Periodic replanning for `fly`, synchronous: the planner node's periodic replan (tsr_planner.receding rule,
    same Planner calls from the same base plan, same tail, through the wire form). A replan solved at the state
    t_k applies from its target t_k + L; in the ROS SIL the controller's lockstep wait makes that so too, so with
    the same base plan the streams are the same (tests/test_replanning.py)."""

    def __init__(self, spec: PlanSpec, replan, base=None):
        from tsr_planner import planner_params
        from tsr_planner.ocp import Planner
        from tsr_planner.receding import ReplanSchedule, trajectory_end_ns
        from tsr_plant import scenario
        from tsr_msgs_py.views import Trajectory

        values = planner_params.defaults()
        values.update(spec.node_values())
        self.cfg = planner_params.config_from_values(values)
        self.dt = float(values["trajectory_dt_s"])
        self.base = base if base is not None else Planner(self.cfg).plan(scenario.initial_state(deviation=False))
        if not self.base.ok:
            raise RuntimeError(f"planning failed: {self.base.reason}")
        traj = self.base.dense(self.dt, start_time=0.0) if self.dt > 0 else self.base.trajectory
        msg = Trajectory(traj.t, traj.x, traj.u, traj.xdot, {}, 0.0).to_msg()
        self.trajectory = Trajectory.from_msg(msg)  # version 0, as the planner node publishes it
        self.capture_ns = trajectory_end_ns(msg)
        self.schedule = ReplanSchedule(replan)
        self.last, self.origin = self.base, 0.0
        self.log: list[dict] = []  # per due replan: index, trigger/target [ns], ok, reason, solve time

    def on_state(self, t_ns: int, t: float, y):
        """(target_ns, version or None if the replan failed) for a state that triggers a due replan, else None."""
        from tsr_planner.ocp import Planner
        from tsr_planner.receding import initial_state, tail_trajectory
        from tsr_msgs_py.views import Trajectory

        trig = self.schedule.on_state(t_ns, self.capture_ns)
        if trig is None or not trig.due:
            return None
        x0, _ = initial_state(self.cfg, y)
        res = Planner(self.cfg).replan(x0, t - self.origin, self.last)
        entry = {"index": trig.index, "trigger_ns": trig.trigger_ns, "target_ns": trig.target_ns, "ok": res.ok,
                 "reason": res.reason, "solve_time_s": res.solve_time_s}
        self.log.append(entry)
        if not res.ok:
            return trig.target_ns, None
        tail = tail_trajectory(res, trig.trigger_ns, trig.target_ns, self.capture_ns, self.dt)
        self.last, self.origin = res, t
        return trig.target_ns, Trajectory.from_msg(tail.to_msg())


def fly(cfg: LoopConfig, trajectory, record_y: bool = True, replanner: Replanner | None = None,
        observer=None) -> LoopResult:
    """One closed-loop run on `trajectory` (wire form). Never raises for a run that goes wrong inside the
    loop: divergence of the integrator or an invalid state ends the run with status 'diverged'. With a
    `replanner` (its base plan should be `trajectory`) the versions it makes apply from their targets.
    `observer(plant)`, optional, is called at every state (t_0 and after each period; it may read the plant's
    truth, beads included, for figures and metrics; it must not change it)."""
    from tsr_controller.tracking import TrajectoryVersions

    w0, c0 = time.perf_counter(), time.process_time()
    versions = None
    flown = {} if trajectory is None else {int(round(trajectory.start_time * 1e9)): trajectory}
    if replanner is not None:
        versions = TrajectoryVersions()
        versions.add(trajectory, 0, replanner.capture_ns)
    if cfg.end_time_s is not None:
        end = float(cfg.end_time_s)
    elif trajectory is not None:
        end = float(trajectory.t[-1])
    else:  # an approach that plans its own reference: its t_f plus the capture hold
        end = approaches.end_time_s(cfg)
    plant, sensor, actuators = build_plant(cfg.plant, end)
    ctrl = approaches.make(cfg, trajectory)  # the chapter's: trajectory.sampler is built once per trajectory
    has_mode = hasattr(ctrl, "mode")
    nav_sensor = None
    if getattr(ctrl, "needs_navigation", False):  # the sensors' outputs, one PeriodInputs per period
        from tsr_plant import plant_params
        from tsr_plant.navigation import NavSensor
        nav_values = plant_defaults()
        nav_values.update(plant_params.check(cfg.plant))
        nav_sensor = NavSensor(plant_params.nav_sensor_config_from_values(nav_values))
        from tsr_msgs_py.nav_views import angle_received  # the attitude as the controller node decodes it
        wants_load_cell = bool(getattr(ctrl, "needs_load_cell", False))
        previous = (0.0, 0.0, 0.0, 0.0)
    period_ns = plant.config.period_ns
    ts, xs, ys, applied, commanded, refs = [], [], [], [], [], []
    modes = {"tracking": 0, "holding_final": 0, "waiting": 0, "invalid_state": 0}
    u_hold = (0.0, 0.0, 0.0, 0.0)  # the plant holds zero until a command arrives
    status, reason = "ok", ""
    command, measure, accept, apply_act, advance = (ctrl.command, sensor.measure, actuators.accept,
                                                     actuators.apply, plant.advance)
    ideal_sensor = sensor.config.ideal  # then the measurement is the true state, bit for bit: skip the copy
    nan6 = (math.nan,) * 6
    ns = 1_000_000_000
    while True:
        x_true = plant.x
        y = x_true.tolist() if ideal_sensor else measure(x_true).tolist()
        t_ns = plant.k * period_ns
        t = t_ns // ns + (t_ns % ns) * 1e-9  # tracking.stamp_time: the float the subscriber sees
        ts.append(t)
        xs.append(x_true)
        if observer is not None:
            observer(plant)
        if record_y:
            ys.append(y)
        if versions is not None:
            t_ns = plant.k * period_ns
            made = replanner.on_state(t_ns, t, y)
            if made is not None and made[1] is not None:
                versions.add(made[1], made[0], replanner.capture_ns)
                flown[made[0]] = made[1]
            sel = versions.on_state(t_ns)
            if sel.trajectory is not None and sel.trajectory is not ctrl.trajectory:
                ctrl.set_trajectory(sel.trajectory)
        if nav_sensor is None:
            u = command(t_ns, y)
        else:
            nav, dep = nav_sensor.measure_plant(plant)
            nav = dataclasses.replace(nav, phi=angle_received(nav.phi))  # the wire form (nav_views.Odometry)
            u = command(t_ns, PeriodInputs(t_ns, tuple(y), nav, dep, previous,
                                           load_cell_C(plant) if wants_load_cell else None))
            u = previous = tuple(float(v) for v in u)
        if has_mode:
            mode, x_ref = ctrl.mode, getattr(ctrl, "x_ref", None)
            modes[mode] = modes.get(mode, 0) + 1
        else:
            mode, x_ref = "tracking", None
        refs.append(x_ref if x_ref is not None else nan6)
        if plant.finished:
            break
        if mode == "invalid_state":
            status, reason = "diverged", f"controller: invalid state at t={t:.3f} s: {y}"
            break
        if accept():
            u_hold = u
        commanded.append(u_hold)
        try:
            a, _mask = advance(apply_act(t, u_hold))
        except FloatingPointError as exc:
            status, reason = "diverged", str(exc)
            break
        applied.append(a)
    stats = plant_statistics(plant)
    stats["dropped_commands"] = actuators.dropped
    return LoopResult(status, reason, np.array(ts), np.array(xs), np.array(ys) if record_y else np.empty((0, 6)),
                      np.array(applied).reshape(-1, 4), np.array(commanded).reshape(-1, 4), np.array(refs), modes,
                      stats, time.perf_counter() - w0, time.process_time() - c0, PlantReport.of_plant(plant), flown,
                      cfg)


def plant_statistics(plant) -> dict:
    """Tension and slack where the plant reports them (Plant.tether_state() when it exists)."""
    out = {"saturated_steps": plant.saturated_steps.tolist(), "steps": int(plant.k)}
    if hasattr(plant, "tether_state"):
        try:
            ts = plant.tether_state()
        except Exception:  # noqa: BLE001  (a plant variant without tether state)
            ts = None
        if isinstance(ts, dict):
            out["tether_state"] = {k: (float(v) if isinstance(v, (int, float, np.floating)) else v)
                                   for k, v in ts.items()}
    if hasattr(plant, "min_tension"):
        out["min_tension_N"] = float(plant.min_tension)
    if hasattr(plant, "slack_steps"):
        out["slack_percent"] = 100.0 * float(plant.slack_steps) / max(1, int(plant.k))
    return out


def summarize(res: LoopResult, trajectory, d: float | None = None, spec=None):
    """The run's RunSummary (tsr_sil.summary.build, the one builder tsr_sil.run uses too) on the true states and
    the applied inputs. `spec`: the RunSpec flown (default: the one the LoopConfig came from, else the default
    spec); `d` overrides the C-B distance of the metrics."""
    from . import summary

    if spec is None:
        spec = getattr(res.config, "spec", None) or RunSpec()
    extra = {}
    if trajectory is None:  # an approach with its own guidance: no chapter reference to track
        from . import approaches
        reference, tf = None, approaches.capture_time_s(spec)
        extra["capture"] = summary.capture_check(spec, res.t, res.x, tf, d, res.applied)
    else:
        reference = summary.reference_of(res.versions, trajectory) if res.versions else trajectory
        tf = float(trajectory.t[-1] + trajectory.start_time)
    return summary.build(spec, runner="core", t=res.t, x=res.x, applied=res.applied, reference=reference,
                         status=res.status, reason=res.reason, plant=res.plant_report,
                         plan_info=dict(getattr(trajectory, "info", {}) or {}), tf_s=tf, wall_s=res.wall_s, d=d,
                         modes=dict(res.modes), dropped_commands=int(res.plant_stats.get("dropped_commands", 0)),
                         processes=False, metrics_from="truth", lockstep_timeouts=0, rejected_commands=0, **extra)


# --------------------------------------------------------------------------------------------- tsr-sil mirror
def config_from_sil_args(args) -> tuple[LoopConfig, PlanSpec]:
    """The LoopConfig and PlanSpec that `tsr-sil` with these parsed arguments flies (through its RunSpec)."""
    from .sil_args import spec_from_args

    spec = spec_from_args(args)
    return spec.loop_config(), spec.plan_spec()
