"""`tsr-sil`: plan through the planner node, then run plant and controller in lockstep to t_f.

In-process (default): planner, plant, controller (and the bag recorder) in this process: planning on
a SingleThreadedExecutor (the planner's service is a coroutine), the lockstep loop on an EventsExecutor
(about 3x faster here; the planner stays idle on the first one).
`--processes`: each node is its own OS process started through its `ros2 run` executable, tied to
this process's life; this process only calls services, watches the children, monitors and records.
"""
from __future__ import annotations

import argparse

from tsr_msgs_py.cli_checks import OneLineParser  # errors: one stderr line, exit 2
import json
import math
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np

from tsr_plant import model
from tsr_plant.plant_core import PLANT_VARIANTS

from .sil_children import ChildDied, Children, executable
from .sil_monitor import Monitor, json_safe, summarize

MODELS = model.VARIANTS
PLANT_MODELS = PLANT_VARIANTS
CONTROLLERS = ("coordinated", "traditional", "open-loop", "attitude-only")
# accepted option ranges (inclusive); the reason is printed with the refusal
RATE_RANGE_HZ = (0.5, 1000.0)
TF_RANGE_S = (1.0, 5000.0)  # the planner's tf_s range
DEVIATION_ANGLE_RANGE_DEG = (-45.0, 45.0)
MIN_TENSION_RANGE_N = (0.0, 1.0)  # above ~1 N no plan within the thrust and deploy limits exists
TIMEOUT_RANGE_S = (1.0, 86400.0)
REPLAN_PERIOD_RANGE_S = (0.0, 5000.0)  # 0: no replanning
REPLAN_MIN_HORIZON_RANGE_S = (1.0, 5000.0)
REPLAN_WAIT_RANGE_S = (0.1, 3600.0)
GRAPH_CHECK_S = 1.0  # wall time spent looking for a TSR graph already running on the domain
# after the plant ended: spinning time without a new sample after which missing samples fail the run
STREAM_IDLE_S = 30.0
# lockstep: wall time the plant waits for the awaited command before the run fails as stalled (generous: a
# loaded machine delays answers by seconds, never by this; a replan wait adds to it)
STALL_TIMEOUT_S = 120.0
CHILD_CHECK_S = 0.02  # wall time between polls of the child processes (a dead node ends the run this soon)


class UsageError(ValueError):
    """A command-line input is not acceptable; the message names it and says why."""


class IncompleteRun(RuntimeError):
    """The plant ended but the runner did not receive every sample: no summary is computed."""


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="tsr-sil", description=__doc__.splitlines()[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--scenario", default="chapter", choices=["chapter"], help="scenario (section 5.3)")
    p.add_argument("--deviation", action="store_true", help="chapter's initial deviations: +0.1 m, +5 deg")
    p.add_argument("--deviation-length", type=float, default=0.1, help="initial length deviation with --deviation [m]")
    p.add_argument("--deviation-angle", type=float, default=5.0, help="initial theta deviation with --deviation [deg]")
    p.add_argument("--model", default="coupled", choices=MODELS, help="model the planner transcribes")
    p.add_argument("--plant-model", default="coupled", choices=PLANT_MODELS,
                   help="model the plant integrates (beads: the lumped-mass elastic tether, the truth plant)")
    p.add_argument("--beads", type=int, default=None, metavar="N",
                   help="beads plant: number of beads on the reference length (default: the plant's, 20)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="set a parameter on every node that declares it (repeatable; e.g. mu=0.0054)")
    p.add_argument("--controller", default="coordinated", choices=CONTROLLERS,
                   help="tracking law; open-loop applies u* only, attitude-only closes only the phi loop")
    p.add_argument("--schedule", default="scheduled", choices=["scheduled", "constant"], help="theta gain schedule")
    p.add_argument("--rate", type=float, default=10.0, help="control rate [Hz]")
    p.add_argument("--tf", type=float, default=None, help="fixed final time for the plan [s] (planner default if unset)")
    p.add_argument("--cost", default="energy", choices=["energy", "fuel"],
                   help="plan objective: energy (the chapter's int 1/2 sum F^2 dt) or fuel (int sum |F| dt; "
                        "a fuel plan takes 0.5-2 min)")
    p.add_argument("--min-tension", type=float, default=None,
                   help="plan with tether tension >= this at every node [N] (default: unconstrained, as the chapter)")
    p.add_argument("--plant-param", action="append", default=[], metavar="NAME=VALUE",
                   help="set a plant-node parameter (repeatable; YAML value syntax, e.g. mu=0.0054)")
    p.add_argument("--controller-param", action="append", default=[], metavar="NAME=VALUE",
                   help="set a controller-node parameter (repeatable)")
    p.add_argument("--planner-param", action="append", default=[], metavar="NAME=VALUE",
                   help="set a planner-node parameter (repeatable)")
    p.add_argument("--vis-period", type=float, default=0.5, metavar="S",
                   help="simulated time between robot pose / tether marker messages (0: every period) [s]")
    p.add_argument("--plan", type=Path, default=None, help="use this saved plan (tsr-plan --out) instead of planning")
    p.add_argument("--bag", type=Path, default=None, help="record the run to this MCAP file")
    p.add_argument("--bag-topics", nargs="+", default=None, help="topics to record (default: all TSR topics)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr, child nodes' stderr discarded")
    p.add_argument("--processes", action="store_true", help="one OS process per node (ros2 run executables)")
    p.add_argument("--timeout", type=float, default=600.0, help="wall-time limit of the whole run [s]")
    p.add_argument("--graph-check", type=float, default=GRAPH_CHECK_S, metavar="S",
                   help="wall time to look for TSR nodes already running on the domain before starting (0: skip) [s]")
    p.add_argument("--replan-period", type=float, default=0.0, metavar="S",
                   help="receding horizon: the planner replans every S s of simulated time from the measured state "
                        "to the same capture time (0: plan once); docs/replanning.md")
    p.add_argument("--replan-latency", type=float, default=0.0, metavar="S",
                   help="a replan triggered at t applies from t + S (the compute delay; 0 <= S < --replan-period)")
    p.add_argument("--replan-min-horizon", type=float, default=20.0, metavar="S",
                   help="replanning ends at the first replan whose remaining horizon t_f - (t + latency) is below S")
    p.add_argument("--replan-wait", type=float, default=60.0, metavar="S",
                   help="wall time the controller defers its answer at a version's start waiting for it, then "
                        "keeps the current one (late replan)")
    add_lockstep_options(p)
    return p


# --- lockstep fault injection and the capture verdict (a block of its own) ------------------------------
CAPTURE_TOLERANCE_M = 0.5  # the campaign's default: C within this of the capture point at t_f is a capture
HOLD_AFTER_RANGE_S = (1e-3, 3600.0)


def add_lockstep_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("lockstep and capture")
    g.add_argument("--hold-command-after", type=float, default=None, metavar="S",
                   help="fault injection: when no command arrives within S s of wall time the plant steps with the "
                        "last one held (then thrusters off) instead of failing the run; the result then depends on "
                        "the machine's load. Off by default: the plant waits for every command and a wait over "
                        f"{STALL_TIMEOUT_S:g} s fails the run as stalled")
    g.add_argument("--capture-tolerance", type=float, default=CAPTURE_TOLERANCE_M, metavar="M",
                   help="a completed run is captured when C ends within M of the capture point [m]")
    g.add_argument("--require-capture", action="store_true",
                   help="exit 3 when the run completed but did not capture")


def validate_lockstep(args) -> None:
    hold = getattr(args, "hold_command_after", None)
    if hold is not None:
        _in_range(hold, HOLD_AFTER_RANGE_S, "--hold-command-after", "s")
    tol = getattr(args, "capture_tolerance", CAPTURE_TOLERANCE_M)
    if not (math.isfinite(tol) and tol > 0):
        raise UsageError(f"--capture-tolerance {tol:g} must be a finite number > 0 m")


def lockstep_fault_values(args) -> dict:
    """Plant parameters of --hold-command-after (empty when off: the plant fails a stalled run)."""
    hold = getattr(args, "hold_command_after", None)
    return {} if hold is None else {"lockstep_timeout_action": "hold", "lockstep_timeout_s": float(hold)}


def capture_verdict(summary: dict, tolerance_m: float) -> dict:
    """completed: the plant reached t_f with complete streams (not diverged); captured: and C within tolerance."""
    completed = not summary.get("diverged")
    err = summary.get("final_error_C_m")
    captured = bool(completed and err is not None and math.isfinite(err) and err <= tolerance_m)
    return {"completed": completed, "captured": captured, "capture_tolerance_m": float(tolerance_m)}


def _in_range(value: float, bounds: tuple[float, float], option: str, unit: str) -> None:
    lo, hi = bounds
    if not (math.isfinite(value) and lo <= value <= hi):
        raise UsageError(f"{option} {value:g} is outside [{lo:g}, {hi:g}] {unit}")


def parse_assignments(items: list[str], option: str) -> dict:
    """NAME=VALUE pairs, values in YAML syntax (numbers, true/false, [lists], strings)."""
    import yaml

    out = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or not name.strip():
            raise UsageError(f"{option} {item!r}: expected NAME=VALUE")
        try:
            value = yaml.safe_load(text) if text.strip() else ""
        except yaml.YAMLError as exc:
            raise UsageError(f"{option} {item!r}: value is not valid YAML ({str(exc).splitlines()[0]})") from None
        value = _numbers(value)
        if any(isinstance(v, float) and not math.isfinite(v) for v in (value if isinstance(value, list) else [value])):
            raise UsageError(f"{option} {item!r}: value must be finite")
        out[name.strip()] = value
    return out


def _numbers(value):
    """YAML 1.1 reads 2e-5 (no dot) as a string: take such strings as the floats they spell."""
    if isinstance(value, list):
        items = [_numbers(v) for v in value]
        if any(isinstance(v, float) for v in items):  # [0.5, 0] is a double array, not a mixed one
            items = [float(v) if isinstance(v, int) and not isinstance(v, bool) else v for v in items]
        return items
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return value
    return value


def validate(args) -> None:
    """Refuse bad options before any work starts (raises UsageError naming the option)."""
    _in_range(args.rate, RATE_RANGE_HZ, "--rate", "Hz")
    if args.tf is not None:
        _in_range(args.tf, TF_RANGE_S, "--tf", "s")
    _in_range(args.deviation_angle, DEVIATION_ANGLE_RANGE_DEG, "--deviation-angle", "deg")
    l0 = 1.0  # scenario.INITIAL_LENGTH_M
    if not (math.isfinite(args.deviation_length) and -l0 < args.deviation_length <= 1000.0):
        raise UsageError(f"--deviation-length {args.deviation_length:g} must be in (-{l0:g}, 1000] m "
                         "(the initial tether length must stay > 0)")
    if args.min_tension is not None:
        _in_range(args.min_tension, MIN_TENSION_RANGE_N, "--min-tension", "N")
    _in_range(args.timeout, TIMEOUT_RANGE_S, "--timeout", "s")
    _in_range(args.vis_period, (0.0, 1e6), "--vis-period", "s")
    _in_range(args.graph_check, (0.0, 600.0), "--graph-check", "s")
    _validate_replan(args)
    validate_lockstep(args)
    if args.beads is not None and not 1 <= args.beads <= 200:
        raise UsageError(f"--beads {args.beads} is outside [1, 200]")
    everyone = parse_assignments(args.param, "--param")
    args.plant_overrides = {**everyone, **parse_assignments(args.plant_param, "--plant-param")}
    if args.beads is not None:
        args.plant_overrides.setdefault("n_beads", int(args.beads))
    args.controller_extra = {**everyone, **parse_assignments(args.controller_param, "--controller-param")}
    args.planner_extra = {**everyone, **parse_assignments(args.planner_param, "--planner-param")}
    if args.plan is not None:
        from tsr_msgs_py.views import Trajectory
        if not args.plan.is_file():
            raise UsageError(f"--plan {args.plan}: no such file")
        try:
            args.saved_plan = Trajectory.load(args.plan)
        except Exception as exc:
            raise UsageError(f"--plan {args.plan}: not a readable trajectory ({exc})") from None
    if args.bag is not None:
        _check_writable(args.bag, "--bag")
        from tsr_msgs_py import cli_checks
        try:  # a real write probe: permission bits say nothing under /proc or on a read-only mount
            cli_checks.check_out_file(args.bag, "--bag")
        except cli_checks.UsageError as exc:
            raise UsageError(str(exc)) from None


def _validate_replan(args) -> None:
    period = float(getattr(args, "replan_period", 0.0))
    latency = float(getattr(args, "replan_latency", 0.0))
    _in_range(period, REPLAN_PERIOD_RANGE_S, "--replan-period", "s")
    if period > 0 and period < 1.0 / args.rate:
        raise UsageError(f"--replan-period {period:g} is below the control period {1.0 / args.rate:g} s")
    if not (math.isfinite(latency) and latency >= 0):
        raise UsageError(f"--replan-latency {latency:g} must be >= 0 s")
    if period == 0 and latency != 0:
        raise UsageError("--replan-latency needs --replan-period > 0")
    if period > 0 and latency >= period:
        raise UsageError(f"--replan-latency {latency:g} must be below --replan-period {period:g} s")
    _in_range(float(getattr(args, "replan_min_horizon", 20.0)), REPLAN_MIN_HORIZON_RANGE_S,
              "--replan-min-horizon", "s")
    _in_range(float(getattr(args, "replan_wait", 60.0)), REPLAN_WAIT_RANGE_S, "--replan-wait", "s")
    if period > 0 and args.plan is not None:
        raise UsageError("--replan-period needs the planner node: not with --plan")


def replanning(args) -> bool:
    return float(getattr(args, "replan_period", 0.0)) > 0


def replan_values(args, controller: bool) -> dict:
    """The replanning parameters of the planner node (controller: plus the wait), empty when off."""
    if not replanning(args):
        return {}
    values = {"replan_period_s": float(args.replan_period), "replan_latency_s": float(args.replan_latency),
              "replan_min_horizon_s": float(args.replan_min_horizon)}
    if controller:
        values["replan_wait_s"] = float(args.replan_wait)
    return values


def _check_writable(path: Path, option: str) -> None:
    if path.is_dir():
        raise UsageError(f"{option} {path}: is a directory")
    parent = path.parent if str(path.parent) else Path(".")
    existing = parent
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise UsageError(f"{option} {path}: {existing} is not a directory")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise UsageError(f"{option} {path}: directory {existing} is not writable")
    if path.exists() and not os.access(path, os.W_OK):
        raise UsageError(f"{option} {path}: file is not writable")


def controller_overrides(kind: str, schedule: str, rate: float) -> dict:
    """Parameters of the controller node for a --controller choice."""
    values = {"gain_schedule": schedule, "control_period_s": 1.0 / rate, "use_sim_time": True}
    if kind in ("coordinated", "traditional"):
        values["mode"] = kind
    elif kind == "open-loop":
        values.update(mode="traditional", k_pl=0.0, k_dl=0.0, k_pth_scheduled=0.0, k_dth_scheduled=0.0,
                      k_pth_constant=0.0, k_dth_constant=0.0, k_pph=0.0, k_dph=0.0)
    elif kind == "attitude-only":
        values.update(mode="traditional", k_pl=0.0, k_dl=0.0, k_pth_scheduled=0.0, k_dth_scheduled=0.0,
                      k_pth_constant=0.0, k_dth_constant=0.0)
    return values


def _progress(msg: str, quiet: bool) -> None:
    if not quiet:
        print(f"[tsr-sil] {msg}", file=sys.stderr, flush=True)


def plant_values(args, tf: float) -> dict:
    values = {"model_variant": args.plant_model, "control_period_s": 1.0 / args.rate,
              "apply_deviation": args.deviation, "deviation_length_m": float(args.deviation_length),
              "deviation_angle_deg": float(args.deviation_angle), "end_time_s": tf, "autostart": False,
              "lockstep_timeout_s": STALL_TIMEOUT_S,
              "visualization_period_s": float(getattr(args, "vis_period", 0.0))}
    if replanning(args):  # the plant must outwait the controller's deferred answer at a version's start
        values["lockstep_timeout_s"] = max(STALL_TIMEOUT_S, float(args.replan_wait) + 5.0)
    values.update(lockstep_fault_values(args))
    values.update(getattr(args, "plant_overrides", {}))
    return values


def planner_values(args) -> dict:
    values = {"model": args.model, "use_sim_time": True, "cost": getattr(args, "cost", "energy")}
    if values["cost"] == "fuel":  # the fuel plan's refinement needs more than the energy plan's defaults
        values.update(max_wall_time_s=120.0, max_refinements=20)
    if args.min_tension is not None:
        values["min_tether_tension_N"] = float(args.min_tension)
    if args.tf is not None:
        values.update(free_tf=False, tf_s=float(args.tf))
    values.update(replan_values(args, controller=False))
    values.update(getattr(args, "planner_extra", {}))
    return values


def _to_params(values: dict):
    from rclpy.parameter import Parameter
    return [Parameter(k, value=v) for k, v in values.items()]


class Interrupted(Exception):
    """SIGINT / SIGTERM shut the ROS context down."""


_STOP: list[int] = []  # signals received; checked between spins so the graph stays valid for the bag


def _on_signal(signum, _frame):
    _STOP.append(signum)


class Loop:
    """Spins the runner's executor, checking signals and child processes between spins."""

    def __init__(self, executor, children: Children):
        self.executor, self.children = executor, children
        self.extra_executors: list = []  # executors the loop spun before (nodes may still be on them)
        self._children_checked = -math.inf

    def once(self, timeout_s: float = 0.05) -> None:
        if _STOP:
            raise Interrupted(f"interrupted by {signal.Signals(_STOP[0]).name}")
        now = time.monotonic()
        if now - self._children_checked >= CHILD_CHECK_S:  # not every spin: a poll per child is a syscall
            self._children_checked = now
            self.children.check()
        self.executor.spin_once(timeout_sec=timeout_s)

    def until(self, pred, timeout_s: float, what: str) -> None:
        deadline = time.monotonic() + timeout_s
        while not pred():
            if time.monotonic() > deadline:
                raise TimeoutError(f"timed out after {timeout_s:.0f} s waiting for {what}")
            self.once()


def _call_trigger(loop: Loop, node, service: str, timeout: float) -> tuple[bool, str]:
    from std_srvs.srv import Trigger

    client = node.create_client(Trigger, service)
    loop.until(lambda: client.service_is_ready(), 30, f"service {service}")
    future = client.call_async(Trigger.Request())
    loop.until(future.done, timeout, f"{service} to answer")
    res = future.result()
    return res.success, res.message


def set_remote_parameters(loop: Loop, node, target: str, values: dict) -> None:
    from rcl_interfaces.srv import SetParameters

    client = node.create_client(SetParameters, f"{target}/set_parameters")
    loop.until(client.service_is_ready, 30, f"{target}/set_parameters")
    req = SetParameters.Request(parameters=[p.to_parameter_msg() for p in _to_params(values)])
    fut = client.call_async(req)
    loop.until(fut.done, 30, f"{target} parameters")
    for r in fut.result().results:
        if not r.successful:
            raise RuntimeError(f"{target} refused parameters {values}: {r.reason}")


def check_graph_is_free(loop: Loop, node, wait_s: float = GRAPH_CHECK_S) -> None:
    """Refuse to run on a domain where TSR nodes already run (leftovers of another run would answer
    our services and publish into our streams)."""
    from tsr_msgs_py import topics

    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline:
        loop.once(0.02)
        busy = [t for t in (topics.STATE, topics.COMMAND, topics.TRAJECTORY) if node.count_publishers(t)]
        if busy:
            names_by = time.monotonic() + 1.0  # node names are discovered a little after the endpoints
            while True:
                owners = sorted({i.node_name for t in busy for i in node.get_publishers_info_by_topic(t)})
                if not any(o.startswith("_NODE_NAME_UNKNOWN") for o in owners) or time.monotonic() > names_by:
                    break
                loop.once(0.02)
            owners = [o if not o.startswith("_NODE_NAME_UNKNOWN") else "(not yet named)" for o in owners]
            raise RuntimeError(f"another TSR graph is running on ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')}"
                               f" (publishers on {', '.join(busy)}: nodes {', '.join(owners)}); stop it or use "
                               "another ROS_DOMAIN_ID")


def _ros_args(values: dict) -> list[str]:
    out = ["--ros-args"]
    for k, v in values.items():
        if isinstance(v, bool):
            v = "true" if v else "false"
        elif isinstance(v, (list, tuple)):
            v = "[" + ", ".join(json.dumps(e) for e in v) + "]"
        out += ["-p", f"{k}:={v}"]
    return out


def start_processes(args, ctrl_values, children: Children) -> None:
    specs = [("plant", "tsr_plant", "plant_node", plant_values(args, 1e6)),
             ("controller", "tsr_controller", "controller_node", ctrl_values)]
    if args.plan is None:
        specs.append(("planner", "tsr_planner", "planner_node", planner_values(args)))
    for name, pkg, exe, values in specs:
        children.start(exe, [executable(pkg, exe), *_ros_args(values)], quiet=args.quiet)


def run(args) -> dict:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions
    from trajectory_msgs.msg import JointTrajectory

    from tsr_msgs_py import topics

    if not hasattr(args, "plant_overrides"):
        validate(args)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    quiet = args.quiet
    _STOP.clear()
    previous = {s: signal.signal(s, _on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    # EventsExecutor: ~3x the lockstep rate of the SingleThreadedExecutor here; but in rclpy 7.1.6 it
    # cannot await coroutine callbacks (the planner's service) nor call subscriptions that take
    # MessageInfo (the recorder's): SystemError. So planning always, and recording, use the former.
    executor = SingleThreadedExecutor()
    loop_executor = EventsExecutor() if not args.bag else None
    children = Children()
    loop = Loop(executor, children)
    nodes, recorder = [], None
    try:
        runner = rclpy.create_node("tsr_sil")
        nodes.append(runner)
        executor.add_node(runner)
        check_graph_is_free(loop, runner, args.graph_check)
        mon = Monitor(runner, 1.0 / args.rate, truth=any(k.startswith("sensor_") for k in args.plant_overrides))
        if args.bag:
            from tsr_msgs_py.recorder_node import BagRecorder
            try:
                args.bag.parent.mkdir(parents=True, exist_ok=True)
                recorder = BagRecorder("tsr_bag_recorder", str(args.bag), topics=args.bag_topics)
            except OSError as exc:
                raise UsageError(f"--bag {args.bag}: {exc.strerror or exc}") from None
            executor.add_node(recorder)
            nodes.append(recorder)
        ctrl_values = controller_overrides(args.controller, args.schedule, args.rate)
        ctrl_values.update(replan_values(args, controller=True))
        ctrl_values.update(args.controller_extra)
        plant = controller = planner = None
        if args.processes:
            start_processes(args, ctrl_values, children)
        else:
            from tsr_controller.controller_node import ControllerNode
            from tsr_plant.plant_node import PlantNode
            try:
                controller = ControllerNode(parameter_overrides=_to_params(ctrl_values))
                plant = PlantNode(parameter_overrides=_to_params(plant_values(args, 1e6)))
            except Exception as exc:
                raise UsageError(f"node parameters refused: {exc}") from None
            nodes += [controller, plant]
            for n in (controller, plant):
                executor.add_node(n)
            if args.plan is None:
                from tsr_planner.planner_node import PlannerNode
                try:
                    planner = PlannerNode(parameter_overrides=_to_params(planner_values(args)))
                except Exception as exc:
                    raise UsageError(f"planner parameters refused: {exc}") from None
                nodes.append(planner)
                executor.add_node(planner)
        # plan
        t0 = time.monotonic()
        if args.plan is not None:
            saved = args.saved_plan
            pub = runner.create_publisher(JointTrajectory, topics.TRAJECTORY, topics.TRAJECTORY_QOS)
            pub.publish(saved.to_msg())
            mon.plan_info = {k: v for k, v in saved.info.items() if not isinstance(v, (list, dict))}
            _progress(f"using saved plan {args.plan}", quiet)
        else:
            _progress(f"planning on the {args.model} model ...", quiet)
            ok, message = _call_trigger(loop, runner, topics.PLAN_SERVICE, args.timeout)
            if not ok:
                raise RuntimeError(f"planning failed: {message}")
            _progress(f"plan: {message}", quiet)
        loop.until(lambda: mon.trajectory is not None, 30, "the trajectory")
        if args.plan is None:
            # the runner re-serves the active plan (latched): a controller restarted after the planner
            # died still gets it
            pub = runner.create_publisher(JointTrajectory, topics.TRAJECTORY, topics.TRAJECTORY_QOS)
            pub.publish(mon.trajectory_msg)
        tf = float(mon.trajectory.t[-1])
        args.tf_used = tf
        mon.end_time_s = tf
        plan_wall = time.monotonic() - t0
        # configure and start the plant
        if args.processes:
            set_remote_parameters(loop, runner, "/plant", {"end_time_s": tf})
            # the controller must hold the plan before the first state, or it answers t = 0 with the
            # safe command (a race that made --processes runs differ)
            loop.until(lambda: int(float(mon.diagnostics.get("tsr_controller", {}).get("trajectories_received", 0)))
                       >= 1, 30, "the controller's trajectory")
        else:
            plant.set_parameters(_to_params({"end_time_s": tf}))
            loop.until(lambda: controller.trajectory is not None, 30, "the controller's trajectory")
        loop.until(lambda: runner.count_publishers(topics.STATE) >= 1
                   and runner.count_publishers(topics.COMMAND) >= 1, 30, "plant and controller")
        recorded = recorder.recorded_topics if recorder is not None else []
        state_subs = 2 + (topics.STATE in recorded)  # controller, monitor, recorder
        command_subs = 1 + (topics.COMMAND in recorded)  # plant, recorder
        truth_subs = (mon.truth is not None) + (topics.TRUTH_STATE in recorded)  # the plant publishes it on demand
        loop.until(lambda: runner.count_subscribers(topics.STATE) >= state_subs
                   and runner.count_subscribers(topics.COMMAND) >= command_subs
                   and runner.count_subscribers(topics.TRUTH_STATE) >= truth_subs, 30, "subscribers")
        _progress(f"closed loop to t_f = {tf:.1f} s at {args.rate:g} Hz ({args.plant_model} plant, "
                  f"{args.controller} control)", quiet)
        if loop_executor is not None:
            for n in nodes:
                # the planner's services are coroutines the EventsExecutor cannot await: it stays idle on the
                # first executor, except when it replans periodically (plain state callback + worker thread)
                if n is not planner or replanning(args):
                    executor.remove_node(n)
                    loop_executor.add_node(n)
            loop.extra_executors.append(loop.executor)
            loop.executor = loop_executor
        t1 = time.monotonic()
        ok, message = _call_trigger(loop, runner, topics.PLANT_START_SERVICE, 30)
        if not ok:
            raise RuntimeError(f"plant did not start: {message}")
        wall = _fly(loop, mon, tf, args, t1, quiet)
        d = float(args.plant_overrides.get("d", model.Params().d))
        out = summarize(mon, d, wall, args, args.plant_model)
        out.update(_run_info(args, mon, wall))
        out["plan_wall_s"] = plan_wall
        if replanning(args):
            out["replanning"] = replan_summary(mon, args)
            busy = wall - out["replanning"]["deferred_wall_s"]
            out["replanning"]["steps_per_s_excluding_waits"] = out["steps"] / busy if busy > 0 else None
            out.update({k: out["replanning"][k] for k in ("replan_count", "replan_solve_time_s", "replan_failures",
                                                          "late_replans")})
        if mon.diverged:
            out["diverged"] = mon.diverged
        return out
    finally:
        if recorder is not None:
            _close_bag(loop, recorder, nodes, children, args, quiet)
        children.stop()
        executor.shutdown()
        if loop_executor is not None:
            loop_executor.shutdown()
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _close_bag(loop: Loop, recorder, nodes: list, children: Children, args, quiet: bool) -> None:
    """Finalize the bag, also after a signal or a failure: first stop the flight (the in-process nodes leave
    the executors, the child processes are stopped), so that the drain takes only what is queued for the
    recorder instead of flying on to t_f (it used to take 50-60 s after a Ctrl-C)."""
    from tsr_msgs_py.recorder_node import drain

    flight_over = [n for n in nodes if n is not recorder]
    for ex in {id(e): e for e in (loop.executor, *loop.extra_executors)}.values():
        for n in flight_over:
            if n in ex.get_nodes():
                ex.remove_node(n)
    if _STOP:
        children.stop()  # interrupted: the children would fly on while the recorder drains
    from rclpy.executors import SingleThreadedExecutor
    ex = SingleThreadedExecutor()
    try:
        for e in (loop.executor, *loop.extra_executors):
            if recorder in e.get_nodes():
                e.remove_node(recorder)
        ex.add_node(recorder)
        drain(ex, recorder)
    except Exception as exc:
        _progress(f"bag drain stopped early: {exc!r}", quiet)
    finally:
        ex.shutdown()
    recorder.close()
    _progress(f"bag {args.bag} closed: {sum(recorder.counts().values())} messages", quiet)


def replan_summary(mon: Monitor, args) -> dict:
    """Periodic replans seen on /tsr/planner/status and the controller's account of the versions."""
    from tsr_planner.receding import percentile

    done = [r for r in mon.replans if r.get("status") in ("success", "failure")]
    ok = [r for r in done if r.get("status") == "success"]
    times = [float(r["solve_time_s"]) for r in done if r.get("solve_time_s", "") != ""]
    ctrl = mon.diagnostics.get("tsr_controller", {})
    stopped = next((r for r in mon.replans if r.get("status") == "stopped"), None)
    return {
        "period_s": float(args.replan_period), "latency_s": float(args.replan_latency),
        "min_horizon_s": float(args.replan_min_horizon), "wait_s": float(args.replan_wait),
        "replan_count": len(ok), "replan_attempts": len(done),
        "replan_failures": len(done) - len(ok),
        "replan_solve_time_s": {"max": max(times) if times else None, "p95": percentile(times, 95),
                                "mean": sum(times) / len(times) if times else None},
        "late_replans": int(float(ctrl.get("late_replans", 0))),
        "versions_applied": int(float(ctrl.get("replans_applied", 0))),
        "discarded_versions": int(float(ctrl.get("discarded_versions", 0))),
        "deferred_states": int(float(ctrl.get("deferred_states", 0))),
        "deferred_wall_s": float(ctrl.get("deferred_wall_s", 0.0)),
        "stopped_at_s": float(stopped["trigger_time_s"]) if stopped else None,
        "failure_reasons": [f"t={float(r['target_time_s']):.1f} s: {r.get('reason', '')}" for r in done
                            if r.get("status") == "failure"],
        "controller_replan_failures": int(float(ctrl.get("replan_failures", 0))),
        "max_deviation_from_plan": _deviation_from_plan(mon),
    }


def _deviation_from_plan(mon: Monitor) -> dict:
    """Largest difference between the replanned versions and the original plan, each over the time it was the
    newest version (l [m], theta and phi [rad], point C [m]): replanning's own drift without disturbances."""
    starts = sorted(mon.versions)
    out = {"l_m": 0.0, "theta_rad": 0.0, "phi_rad": 0.0, "C_m": 0.0}
    if len(starts) < 2:
        return out
    plan = mon.versions[starts[0]]
    for i, start in enumerate(starts[1:], 1):
        v = mon.versions[start]
        t_abs = v.t + v.start_time
        if i + 1 < len(starts):
            t_abs = t_abs[t_abs < starts[i + 1] * 1e-9]
        for t in t_abs:
            a = plan.sample(float(t) - plan.start_time)[0]
            b = v.sample(float(t) - v.start_time)[0]
            ca = np.array([a[0] * math.cos(a[2]), -a[0] * math.sin(a[2])])
            cb = np.array([b[0] * math.cos(b[2]), -b[0] * math.sin(b[2])])
            for key, val in (("l_m", abs(a[0] - b[0])), ("theta_rad", abs(a[2] - b[2])),
                             ("phi_rad", abs(a[4] - b[4])), ("C_m", float(np.linalg.norm(ca - cb)))):
                out[key] = max(out[key], float(val))
    return out


def _fly(loop: Loop, mon: Monitor, tf: float, args, t1: float, quiet: bool) -> float:
    """Spin until the plant ended and every state (and applied command) up to its end arrived. No fixed grace:
    after the end the runner waits as long as samples keep arriving, and fails the run (IncompleteRun, with the
    counts) only after STREAM_IDLE_S of spinning without one. A plant that stalled fails the run with its reason."""
    deadline = t1 + args.timeout
    last_report = t1
    idle_s, received = 0.0, -1
    while True:
        before = time.monotonic()
        loop.once()
        now = time.monotonic()
        if mon.finished:  # cached; "stalled" is one of the plant's ends
            if mon.stalled:
                raise RuntimeError(f"plant {mon.stalled}")
            missing = mon.streams_missing(mon.end_k())
            if not any(missing.values()):
                break
            if mon.received() != received:
                received, idle_s = mon.received(), 0.0
            else:
                # spin time without a new sample; a pause of this process (SIGSTOP) counts one spin at most
                idle_s += min(now - before, 0.25)
                if idle_s > STREAM_IDLE_S:
                    raise IncompleteRun(f"the plant ended at t = {mon.end_k() * mon.period_ns * 1e-9:.1f} s but "
                                        f"{_missing_text(missing)} did not arrive ({STREAM_IDLE_S:g} s of spinning "
                                        "without a new sample): no summary from incomplete streams")
        if now > deadline:
            raise TimeoutError(f"closed loop did not finish within {args.timeout:g} s "
                               f"(last state at t = {mon.latest_state_time():.1f} s of {tf:.1f} s)")
        if not quiet and now - last_report > 2.0:
            last_report = now
            _progress(f"t = {mon.latest_state_time():7.1f} / {tf:.1f} s", quiet)
    return time.monotonic() - t1


def _missing_text(missing: dict) -> str:
    return ", ".join(f"{n} {name.replace('_', ' ')}" for name, n in missing.items() if n)


def _run_info(args, mon: Monitor, wall_s: float) -> dict:
    traj = mon.trajectory
    sim = mon.latest_state_time()
    steps = max(0, len(mon.states) - 1)
    out = {
        "scenario": args.scenario, "deviation": bool(args.deviation),
        "plan_model": str(mon.plan_info.get("model", args.model)),
        "plant_model": args.plant_model, "controller": args.controller, "gain_schedule": args.schedule,
        "rate_hz": args.rate, "processes": bool(args.processes),
        "plan": dict(mon.plan_info),
        "plant_param": dict(args.plant_overrides),
        "tf_s": float(traj.t[-1] + traj.start_time) if traj is not None else None,
        "wall_s": wall_s, "real_time_factor": sim / wall_s if wall_s > 0 else None,
        "steps_per_s": steps / wall_s if wall_s > 0 else None,
    }
    if args.bag:
        out["bag"] = str(args.bag)
    return out


def format_summary(s: dict) -> str:
    f = s["fuel"]
    verdict = ("captured" if s.get("captured") else "NOT captured") + \
        f" (C within {s.get('capture_tolerance_m', CAPTURE_TOLERANCE_M):g} m of the capture point at t_f)"
    lines = [
        f"run {s.get('status', '?')}: {verdict}",
        f"plan: {s['plan_model']} model, t_f = {s['tf_s']:.1f} s; plant: {s['plant_model']}; "
        f"controller: {s['controller']} ({s['gain_schedule']} gains); deviation: {s['deviation']}",
        f"final error to capture point: C {s['final_error_C_m'] * 1e3:.1f} mm, B {s['final_error_B_m']:.3f} m",
    ]
    if "max_error_l" in s:
        settled = s.get("settling_time_s")
        settled = f"{settled:.1f} s" if isinstance(settled, (int, float)) and math.isfinite(settled) else "never"
        lines.append(f"tracking error max / rms: l {s['max_error_l']:.4f} / {s['rms_error_l']:.4f} m, "
                     f"theta {s['max_error_theta']:.2e} / {s['rms_error_theta']:.2e} rad, "
                     f"phi {s['max_error_phi']:.2e} / {s['rms_error_phi']:.2e} rad; "
                     f"settled (C within 0.05 m) at {settled}")
    lines.append(f"fuel: F_Bx {f['F_Bx']:.3f}, F_Bz {f['F_Bz']:.3f}, F_M {f['F_M']:.3f}, total {f['total']:.3f} N s;"
                 f" J = {f['J']:.4f} N^2 s")
    sat = ", ".join(f"{k} {v:.1f}%" for k, v in s["saturation_percent"].items())
    clipped = ", ".join(f"{k} {v:.1f}%" for k, v in s["controller_clipped_percent"].items())
    lines.append(f"saturation (applied input on a limit): {sat}; clipped by the controller: {clipped}")
    if s["lockstep_timeouts"] or s["rejected_commands"]:
        lines.append(f"WARNING: {s['lockstep_timeouts']} lockstep timeouts, {s['rejected_commands']} rejected commands")
    st = s.get("stream", {})
    ignored = sum(st.get("states_ignored", {}).values()) + sum(st.get("applied_ignored", {}).values())
    if st.get("states_missing") or ignored or st.get("trajectories_rejected"):
        lines.append(f"WARNING: {st.get('states_missing')} states missing; ignored {st.get('states_ignored')} states, "
                     f"{st.get('applied_ignored')} applied commands, {st.get('trajectories_rejected')} trajectories"
                     f" (last: {st.get('last_ignored_reason')})")
    if s.get("min_tether_tension_N") is not None:
        lines.append(f"tether tension at C: min {s['min_tether_tension_N']:.4f} N, slack (< 0) "
                     f"{s['slack_percent']:.1f}% of the periods")
    if s.get("diverged"):
        lines.append(f"WARNING: plant {s['diverged']}")
    if s.get("replanning"):
        r = s["replanning"]
        st = r["replan_solve_time_s"]
        times = f"max {st['max']:.3f} s, p95 {st['p95']:.3f} s" if st["max"] is not None else "none"
        lines.append(f"replanning every {r['period_s']:g} s (latency {r['latency_s']:g} s): {r['replan_count']} "
                     f"replans, {r['replan_failures']} failed, {r['late_replans']} late; solve time {times}")
    lines.append(f"wall {s['wall_s']:.2f} s, real-time factor {s['real_time_factor']:.0f}x, "
                 f"{s['steps_per_s']:.0f} steps/s")
    if s.get("bag"):
        lines.append(f"bag: {s['bag']}")
    return "\n".join(lines)


def _fail(args, message: str, code: int) -> int:
    if getattr(args, "json", False):
        print(json.dumps({"status": "failure", "reason": message}))
    else:
        print(f"tsr-sil: {message}", file=sys.stderr)
    return code


def main(argv=None) -> int:
    try:
        args = build_parser().parse_args(argv)
        try:
            validate(args)
        except UsageError as exc:
            print(f"tsr-sil: {exc}", file=sys.stderr)
            return 2
        try:
            summary = run(args)
        except UsageError as exc:
            print(f"tsr-sil: {exc}", file=sys.stderr)
            return 2
        except (RuntimeError, TimeoutError, ChildDied) as exc:
            return _fail(args, str(exc), 1)
        summary.update(capture_verdict(summary, args.capture_tolerance))
        summary["status"] = ("diverged" if summary.get("diverged") else "success" if summary["captured"]
                             else "missed")
        summary = json_safe(summary)
        print(json.dumps(summary, allow_nan=False) if args.json else format_summary(summary))
        if summary["status"] == "diverged":
            return 1
        return 3 if summary["status"] == "missed" and args.require_capture else 0
    except (KeyboardInterrupt, Interrupted):
        print("tsr-sil: interrupted; the bag (if any) is finalized", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
