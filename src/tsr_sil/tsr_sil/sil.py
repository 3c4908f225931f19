"""`tsr-sil`: plan through the planner node, then run plant and controller in lockstep to t_f.

In-process (default): planner, plant, controller (and the bag recorder) in this process: planning on
a SingleThreadedExecutor (the planner's service is a coroutine), the lockstep loop on an EventsExecutor
(about 3x faster here; the planner stays idle on the first one).
`--processes`: each node is its own OS process started through its `ros2 run` executable, tied to
this process's life; this process only calls services, watches the children, monitors and records.
An own-guidance approach (--approach tether-aware, free-flyer): no planner node, no plan; the controller node
runs the approach (its `approach` parameter) on the plant's navigation and deployer readings, to t_f + 20 s.
Size: one file for the runner's one flow (start, plan, fly, summarize, close the bag), ~520 lines.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np

from .sil_args import (CONTROLLERS, GRAPH_CHECK_S, MODELS, PLANT_MODELS, UsageError,  # noqa: F401  (the CLI)
                       build_parser, parse_assignments, spec_from_args, options_from_args, validate)
from . import approaches
from .sil_children import ChildDied, Children, executable
from .sil_monitor import IncompleteStreams, Monitor, json_safe, stream_report
from .spec import RunnerOptions, RunSpec
from .summary import (PlantReport, RunSummary, build as build_summary, capture_check, format_summary,  # noqa: F401
                      reference_of)

# after the plant ended: spinning time without a new sample after which missing samples fail the run
STREAM_IDLE_S = 30.0
# lockstep: wall time the plant waits for the awaited command before the run fails as stalled (generous: a
# loaded machine delays answers by seconds, never by this; a replan wait adds to it)
STALL_TIMEOUT_S = 120.0
CHILD_CHECK_S = 0.02  # wall time between polls of the child processes (a dead node ends the run this soon)


IncompleteRun = IncompleteStreams  # the plant ended but not every sample arrived: no summary is computed


def _progress(msg: str, quiet: bool) -> None:
    if not quiet:
        print(f"[tsr-sil] {msg}", file=sys.stderr, flush=True)


def plant_values(spec: RunSpec, options: RunnerOptions, tf: float) -> dict:
    """The plant node's parameters: the spec's physics and the runner's settings (end, start, lockstep)."""
    values = {"end_time_s": tf, "autostart": False, "lockstep_timeout_s": STALL_TIMEOUT_S,
              "visualization_period_s": float(options.visualization_period_s)}
    if spec.replanning.on:  # the plant must outwait the controller's deferred answer at a version's start
        values["lockstep_timeout_s"] = max(STALL_TIMEOUT_S, float(spec.replanning.wait_s) + 5.0)
    if options.hold_command_after_s is not None:  # fault injection: step with the held command (load-dependent)
        values.update(lockstep_timeout_action="hold", lockstep_timeout_s=float(options.hold_command_after_s))
    # the readings every period only when the controller answers from them (a chapter run: while recorded)
    values["publish_navigation"] = not approaches.uses_plan(spec.approach)
    values.update(spec.plant_values())  # the user's --plant-param (e.g. lockstep_timeout_s) has the last word
    return values


def controller_values(spec: RunSpec) -> dict:
    values = {**spec.controller_values(), "use_sim_time": True}
    if spec.approach != "chapter":  # the controller node runs the approach (what the core loop builds it from)
        values.update(approach=approaches.node_approach(spec.approach),
                      approach_tf_s=approaches.capture_time_s(spec))
    return values


def planner_values(spec: RunSpec) -> dict:
    return {**spec.planner_values(), "use_sim_time": True}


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


def start_processes(spec: RunSpec, options: RunnerOptions, children: Children) -> None:
    nodes = [("plant", "tsr_plant", "plant_node", plant_values(spec, options, 1e6)),
             ("controller", "tsr_controller", "controller_node", controller_values(spec))]
    if spec.plan_file is None and approaches.uses_plan(spec.approach):
        nodes.append(("planner", "tsr_planner", "planner_node", planner_values(spec)))
    for name, pkg, exe, values in nodes:
        children.start(exe, [executable(pkg, exe), *_ros_args(values)], quiet=options.quiet)


def run(spec: RunSpec | argparse.Namespace, options: RunnerOptions | None = None) -> RunSummary:
    """Fly `spec` through the ROS graph (planner, plant, controller nodes; in this process or one process each)
    and summarize it (tsr_sil.summary.build, as tsr_sil.fly). A parsed tsr-sil Namespace is converted first
    (spec_from_args / options_from_args)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions
    from trajectory_msgs.msg import JointTrajectory

    from tsr_msgs_py import topics

    if isinstance(spec, argparse.Namespace):
        spec, options = validate(spec)
    options = options or RunnerOptions()
    if approaches.node_approach(spec.approach) is None:
        raise UsageError(f"approach {spec.approach}: the core loop only (tsr_sil.fly): the controller node runs "
                         "chapter, tether-aware and free-flyer; a perfect load cell at C reads the truth plant")
    own_guidance = not approaches.uses_plan(spec.approach)  # no chapter plan: the controller plans its guidance
    bag = Path(options.bag) if options.bag else None
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    quiet = options.quiet
    _STOP.clear()
    previous = {s: signal.signal(s, _on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    children = Children()
    nodes, recorder, executor, loop_executor = [], None, None, None
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    try:  # from here on the finally shuts the context down, whatever fails
        # EventsExecutor: ~3x the lockstep rate of the SingleThreadedExecutor here; but in rclpy 7.1.6 it
        # cannot await coroutine callbacks (the planner's service) nor call subscriptions that take
        # MessageInfo (the recorder's): SystemError. So planning always, and recording, use the former.
        executor = SingleThreadedExecutor()
        loop_executor = EventsExecutor() if bag is None else None
        loop = Loop(executor, children)
        runner = rclpy.create_node("tsr_sil")
        nodes.append(runner)
        executor.add_node(runner)
        check_graph_is_free(loop, runner, options.graph_check_s)
        bridge = None
        if options.foxglove_port is not None:  # the live view: a Foxglove WebSocket server in this process
            from tsr_msgs_py.foxglove_bridge import start_bridge
            try:
                bridge = start_bridge(options.foxglove_port)
            except ValueError as exc:  # LiveError (port in use, bad host) or ParameterRefused
                raise UsageError(f"--foxglove {options.foxglove_port}: {exc}") from None
            nodes.append(bridge)
            executor.add_node(bridge)
            _progress(f"Foxglove live view on {bridge.url}", quiet)
        mon = Monitor(runner, 1.0 / spec.rate_hz, truth=any(k.startswith("sensor_") for k in spec.plant_values()))
        if bag is not None:
            from tsr_msgs_py.recorder_node import BagRecorder
            topics_ = list(options.bag_topics) if options.bag_topics else None
            if topics_ == ["all"]:
                topics_ = "all"
            try:
                bag.parent.mkdir(parents=True, exist_ok=True)
                recorder = BagRecorder("tsr_bag_recorder", str(bag), topics=topics_)
            except OSError as exc:
                raise UsageError(f"--bag {bag}: {exc.strerror or exc}") from None
            executor.add_node(recorder)
            nodes.append(recorder)
        plant = controller = planner = None
        if options.processes:
            start_processes(spec, options, children)
        else:
            from tsr_controller.controller_node import ControllerNode
            from tsr_plant.plant_node import PlantNode
            try:
                controller = ControllerNode(parameter_overrides=_to_params(controller_values(spec)))
                plant = PlantNode(parameter_overrides=_to_params(plant_values(spec, options, 1e6)))
            except Exception as exc:
                raise UsageError(f"node parameters refused: {exc}") from None
            nodes += [controller, plant]
            for n in (controller, plant):
                executor.add_node(n)
            if spec.plan_file is None and not own_guidance:
                from tsr_planner.planner_node import PlannerNode
                try:
                    planner = PlannerNode(parameter_overrides=_to_params(planner_values(spec)))
                except Exception as exc:
                    raise UsageError(f"planner parameters refused: {exc}") from None
                nodes.append(planner)
                executor.add_node(planner)
        # plan
        t0 = time.monotonic()
        if own_guidance:
            _progress(f"approach {spec.approach}: the controller flies its own guidance (no chapter plan)", quiet)
        elif spec.plan_file is not None:
            from tsr_msgs_py.views import Trajectory
            saved = Trajectory.load(spec.plan_file)
            pub = runner.create_publisher(JointTrajectory, topics.TRAJECTORY, topics.TRAJECTORY_QOS)
            pub.publish(saved.to_msg())
            mon.plan_info = {k: v for k, v in saved.info.items() if not isinstance(v, (list, dict))}
            _progress(f"using saved plan {spec.plan_file}", quiet)
        else:
            _progress(f"planning on the {spec.plan_model} model ...", quiet)
            ok, message = _call_trigger(loop, runner, topics.PLAN_SERVICE, options.timeout_s)
            if not ok:
                raise RuntimeError(f"planning failed: {message}")
            _progress(f"plan: {message}", quiet)
        if not own_guidance:
            loop.until(lambda: mon.trajectory is not None, 30, "the trajectory")
        if spec.plan_file is None and not own_guidance:
            # the runner re-serves the active plan (latched): a controller restarted after the planner
            # died still gets it
            pub = runner.create_publisher(JointTrajectory, topics.TRAJECTORY, topics.TRAJECTORY_QOS)
            pub.publish(mon.trajectory_msg)
        if spec.end_time_s is not None:
            tf = float(spec.end_time_s)
        else:
            tf = approaches.end_time_s(spec) if own_guidance else float(mon.trajectory.t[-1])
        mon.end_time_s = tf
        plan_wall = time.monotonic() - t0
        # configure and start the plant
        if options.processes:
            set_remote_parameters(loop, runner, "/plant", {"end_time_s": tf})
            # the controller must hold the plan before the first state, or it answers t = 0 with the
            # safe command (a race that made --processes runs differ); an approach plans its own at start-up
            if not own_guidance:
                loop.until(lambda: int(float(mon.diagnostics.get("tsr_controller", {}).get(
                    "trajectories_received", 0))) >= 1, 30, "the controller's trajectory")
        else:
            plant.set_parameters(_to_params({"end_time_s": tf}))
            if not own_guidance:
                loop.until(lambda: controller.trajectory is not None, 30, "the controller's trajectory")
        loop.until(lambda: runner.count_publishers(topics.STATE) >= 1
                   and runner.count_publishers(topics.COMMAND) >= 1, 30, "plant and controller")
        recorded = list(recorder.recorded_topics) if recorder is not None else []
        recorded += list(bridge.topics) if bridge is not None else []  # the live view subscribes like a recorder
        state_subs = 2 + recorded.count(topics.STATE)  # controller, monitor, recorder, live view
        command_subs = 1 + recorded.count(topics.COMMAND)  # plant, recorder, live view
        truth_subs = (mon.truth is not None) + recorded.count(topics.TRUTH_STATE)  # published on demand
        reading_subs = {t: int(own_guidance) + recorded.count(t) for t in (topics.NAV_ODOMETRY, topics.DEPLOYER_STATE)}
        loop.until(lambda: runner.count_subscribers(topics.STATE) >= state_subs
                   and runner.count_subscribers(topics.COMMAND) >= command_subs
                   and runner.count_subscribers(topics.TRUTH_STATE) >= truth_subs
                   and all(runner.count_subscribers(t) >= n for t, n in reading_subs.items()), 30, "subscribers")
        _progress(f"closed loop to t_f = {tf:.1f} s at {spec.rate_hz:g} Hz ({spec.plant_model} plant, "
                  f"{spec.controller} control)", quiet)
        if loop_executor is not None:
            for n in nodes:
                # the planner's services are coroutines the EventsExecutor cannot await: it stays idle on the
                # first executor, except when it replans periodically (plain state callback + worker thread)
                if n is not planner or spec.replanning.on:
                    executor.remove_node(n)
                    loop_executor.add_node(n)
            loop.extra_executors.append(loop.executor)
            loop.executor = loop_executor
        t1 = time.monotonic()
        ok, message = _call_trigger(loop, runner, topics.PLANT_START_SERVICE, 30)
        if not ok:
            raise RuntimeError(f"plant did not start: {message}")
        wall = _fly(loop, mon, tf, options.timeout_s, t1, quiet)
        out = summarize(spec, options, mon, tf, wall)
        out["plan_wall_s"] = plan_wall
        if spec.replanning.on:
            out["replanning"] = replan_summary(mon, spec)
            busy = wall - out["replanning"]["deferred_wall_s"]
            out["replanning"]["steps_per_s_excluding_waits"] = out["steps"] / busy if busy > 0 else None
            out.update({k: out["replanning"][k] for k in ("replan_count", "replan_solve_time_s", "replan_failures",
                                                          "late_replans")})
        return out
    finally:
        if recorder is not None:
            _close_bag(loop, recorder, nodes, children, bag, quiet)
        children.stop()
        for ex in (executor, loop_executor):
            if ex is not None:
                ex.shutdown()
        try:
            for n in nodes:
                n.destroy_node()
        finally:
            rclpy.try_shutdown()  # a context left initialized would refuse the next run in this process
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _close_bag(loop: Loop, recorder, nodes: list, children: Children, bag: Path, quiet: bool) -> None:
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
    _progress(f"bag {bag} closed: {sum(recorder.counts().values())} messages", quiet)


def summarize(spec: RunSpec, options: RunnerOptions, mon: Monitor, tf: float, wall_s: float) -> RunSummary:
    """The RunSummary of the monitored streams (the one builder, tsr_sil.summary.build); only of complete
    streams (IncompleteRun otherwise: never a summary of part of the run)."""
    from tsr_plant import model

    end_k = mon.end_k()
    missing = mon.streams_missing(end_k) if end_k >= 0 else {"plant end": 1}
    if any(missing.values()):
        raise IncompleteRun(f"incomplete streams, no summary: missing {missing}")

    states, applied = mon.aligned()
    n = min(len(states) - 1, len(applied))
    plant_diag = mon.diagnostics.get("tsr_plant", {})
    ctrl_diag = mon.diagnostics.get("tsr_controller", {})
    final = mon.final_plant_values()
    traj = mon.trajectory
    extra, tf_s = {}, float(traj.t[-1] + traj.start_time) if traj is not None else None
    if not approaches.uses_plan(spec.approach):  # own guidance: the capture at its t_f, as tsr_sil.fly's summary
        traj, tf_s = None, approaches.capture_time_s(spec)
        t_, x_ = (states[:, 0], states[:, 1:]) if len(states) else ([], [])
        extra["capture"] = capture_check(spec, t_, x_, tf_s, None, applied[:n, 1:])
    return build_summary(
        spec, runner="ros", t=states[:, 0] if len(states) else [], x=states[:, 1:] if len(states) else [],
        applied=applied[:n, 1:], reference=reference_of(mon.versions, traj), status="ok", reason="",
        plant=PlantReport.of_status(final), plan_info=mon.plan_info, tf_s=tf_s, wall_s=wall_s,
        lockstep_timeouts=int(float(plant_diag.get("lockstep_timeouts", -1))),
        rejected_commands=int(float(plant_diag.get("rejected_commands", -1))),
        dropped_commands=int(float(final["dropped_commands"])) if "dropped_commands" in final else None,
        controller_clipped_percent={name: 100.0 * int(float(ctrl_diag.get(f"saturated_steps_{name}", 0))) / max(1, n)
                                    for name in model.INPUT_NAMES},
        stream=stream_report(mon, int(round(tf * 1e9 / mon.period_ns))),
        metrics_from="truth" if mon.truth is not None and len(mon.truth) else "state",
        processes=bool(options.processes), bag=options.bag, diverged=mon.diverged or "", **extra)


def replan_summary(mon: Monitor, spec: RunSpec) -> dict:
    """Periodic replans seen on /tsr/planner/status and the controller's account of the versions."""
    from tsr_planner.receding import percentile

    done = [r for r in mon.replans if r.get("status") in ("success", "failure")]
    ok = [r for r in done if r.get("status") == "success"]
    times = [float(r["solve_time_s"]) for r in done if r.get("solve_time_s", "") != ""]
    ctrl = mon.diagnostics.get("tsr_controller", {})
    stopped = next((r for r in mon.replans if r.get("status") == "stopped"), None)
    return {
        "period_s": float(spec.replanning.period_s), "latency_s": float(spec.replanning.latency_s),
        "min_horizon_s": float(spec.replanning.min_horizon_s), "wait_s": float(spec.replanning.wait_s),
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


def _fly(loop: Loop, mon: Monitor, tf: float, timeout_s: float, t1: float, quiet: bool) -> float:
    """Spin until the plant ended and every state (and applied command) up to its end arrived. No fixed grace:
    after the end the runner waits as long as samples keep arriving, and fails the run (IncompleteRun, with the
    counts) only after STREAM_IDLE_S of spinning without one. A plant that stalled fails the run with its reason."""
    deadline = t1 + timeout_s
    last_report = t1 - 3.0  # the first spin reports: a flight shows its progress from t = 0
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
            raise TimeoutError(f"closed loop did not finish within {timeout_s:g} s "
                               f"(last state at t = {mon.latest_state_time():.1f} s of {tf:.1f} s)")
        if not quiet and now - last_report > 2.0:
            last_report = now
            _progress(f"t = {mon.latest_state_time():7.1f} / {tf:.1f} s", quiet)
    return time.monotonic() - t1


def _missing_text(missing: dict) -> str:
    return ", ".join(f"{n} {name.replace('_', ' ')}" for name, n in missing.items() if n)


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
            spec, options = validate(args)
        except UsageError as exc:
            print(f"tsr-sil: {exc}", file=sys.stderr)
            return 2
        try:
            if approaches.node_approach(spec.approach) is None:  # a perfect load cell: the core loop only
                from .core_run import fly
                if not args.quiet:
                    print(f"tsr-sil: approach {spec.approach} flies the core loop (in-process, no ROS graph)",
                          file=sys.stderr)
                summary = fly(spec)
            else:
                summary = run(spec, options)
        except UsageError as exc:
            print(f"tsr-sil: {exc}", file=sys.stderr)
            return 2
        except (RuntimeError, TimeoutError, ChildDied) as exc:
            return _fail(args, str(exc), 1)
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
