"""`tsr-sil`: plan through the planner node, then run plant and controller in lockstep to t_f.

In-process (default): planner, plant, controller (and the bag recorder) on one executor.
`--processes`: each node is its own OS process started through its `ros2 run` executable; this
process only calls services, monitors and records.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from tsr_plant import model

MODELS = model.VARIANTS


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="tsr-sil", description=__doc__.splitlines()[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--scenario", default="chapter", choices=["chapter"], help="scenario (section 5.3)")
    p.add_argument("--deviation", action="store_true", help="chapter's initial deviations: +0.1 m, +5 deg")
    p.add_argument("--deviation-length", type=float, default=0.1, help="initial length deviation with --deviation [m]")
    p.add_argument("--deviation-angle", type=float, default=5.0, help="initial theta deviation with --deviation [deg]")
    p.add_argument("--model", default="coupled", choices=MODELS, help="model the planner transcribes")
    p.add_argument("--plant-model", default="coupled", choices=MODELS, help="model the plant integrates")
    p.add_argument("--controller", default="coordinated", choices=["coordinated", "traditional", "open-loop",
                                                                   "attitude-only"],
                   help="tracking law; open-loop applies u* only, attitude-only closes only the phi loop")
    p.add_argument("--schedule", default="scheduled", choices=["scheduled", "constant"], help="theta gain schedule")
    p.add_argument("--rate", type=float, default=10.0, help="control rate [Hz]")
    p.add_argument("--tf", type=float, default=None, help="fixed final time for the plan [s] (planner default if unset)")
    p.add_argument("--min-tension", type=float, default=None,
                   help="plan with tether tension >= this at every node [N] (default: unconstrained, as the chapter)")
    p.add_argument("--plan", type=Path, default=None, help="use this saved plan (tsr-plan --out) instead of planning")
    p.add_argument("--bag", type=Path, default=None, help="record the run to this MCAP file")
    p.add_argument("--bag-topics", nargs="+", default=None, help="topics to record (default: all TSR topics)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument("--processes", action="store_true", help="one OS process per node (ros2 run executables)")
    p.add_argument("--timeout", type=float, default=600.0, help="wall-time limit of the whole run [s]")
    return p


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


class Monitor:
    """Collects states, applied inputs and the trajectory from the graph."""

    def __init__(self, node):
        from sensor_msgs.msg import JointState
        from trajectory_msgs.msg import JointTrajectory
        from tsr_msgs_py import topics

        self.states, self.applied, self.trajectory, self.plant_status = [], [], None, []
        node.create_subscription(JointState, topics.STATE, self._on_state, 1000)
        node.create_subscription(JointState, topics.APPLIED_COMMAND, self._on_applied, 1000)
        node.create_subscription(JointTrajectory, topics.TRAJECTORY, self._on_traj, topics.TRAJECTORY_QOS)
        from diagnostic_msgs.msg import DiagnosticArray
        node.create_subscription(DiagnosticArray, topics.PLANT_STATUS,
                                 lambda m: self.plant_status.extend(m.status), topics.STATUS_QOS)
        node.create_subscription(DiagnosticArray, topics.PLANNER_STATUS, self._on_plan_status, topics.STATUS_QOS)
        node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self._on_diagnostics, 1000)
        self.plan_info: dict = {}
        self.diagnostics: dict[str, dict] = {}  # last values per status name (tsr_plant, tsr_controller)

    def _on_diagnostics(self, msg):
        from tsr_msgs_py.views import diagnostic_values
        for status in msg.status:
            self.diagnostics[status.name] = diagnostic_values(status)

    def _on_plan_status(self, msg):
        from tsr_msgs_py.views import diagnostic_values
        for status in msg.status:
            self.plan_info = diagnostic_values(status)

    def _on_state(self, msg):
        from tsr_msgs_py.views import State
        s = State.from_msg(msg)
        self.states.append(np.concatenate([[s.t], s.x]))

    def _on_applied(self, msg):
        from tsr_msgs_py.views import Command
        c = Command.from_msg(msg)
        self.applied.append(np.concatenate([[c.t], c.u]))

    def _on_traj(self, msg):
        from tsr_msgs_py.views import Trajectory
        self.trajectory = Trajectory.from_msg(msg)

    @property
    def finished(self) -> bool:
        return any(s.message.startswith(("finished", "diverged")) for s in self.plant_status)


def summarize(mon: Monitor, d: float, wall_s: float, args) -> dict:
    from tsr_msgs_py import metrics

    states = np.array(sorted(mon.states, key=lambda r: r[0]))
    applied = np.array(sorted(mon.applied, key=lambda r: r[0]))
    n = min(len(states) - 1, len(applied))
    out = metrics.summary(states[:, 0], states[:, 1:], applied[:n, 1:], d, mon.trajectory)
    tension = np.array([model.tether_force_at_C(x, u, args.plant_model)[0]
                        for x, u in zip(states[:n, 1:], applied[:n, 1:])])
    plant_diag = mon.diagnostics.get("tsr_plant", {})
    ctrl_diag = mon.diagnostics.get("tsr_controller", {})
    out["lockstep_timeouts"] = int(plant_diag.get("lockstep_timeouts", -1))
    out["rejected_commands"] = int(plant_diag.get("rejected_commands", -1))
    # periods at which the controller clipped its own output (not just a planned input on a bound)
    out["controller_clipped_percent"] = {
        name: 100.0 * int(ctrl_diag.get(f"saturated_steps_{name}", 0)) / max(1, n) for name in model.INPUT_NAMES}
    out["min_tether_tension_N"] = float(tension.min())
    out["slack_percent"] = 100.0 * float(np.mean(tension < 0))
    traj = mon.trajectory
    out.update({
        "scenario": args.scenario, "deviation": bool(args.deviation),
        "plan_model": str(mon.plan_info.get("model", args.model)),
        "plant_model": args.plant_model, "controller": args.controller, "gain_schedule": args.schedule,
        "rate_hz": args.rate, "processes": bool(args.processes),
        "plan": dict(mon.plan_info),
        "tf_s": float(traj.t[-1]) if traj is not None else None,
        "wall_s": wall_s, "real_time_factor": out["sim_time_s"] / wall_s if wall_s > 0 else None,
        "steps_per_s": out["steps"] / wall_s if wall_s > 0 else None,
    })
    if args.bag:
        out["bag"] = str(args.bag)
    return out


def plant_values(args, tf: float) -> dict:
    return {"model_variant": args.plant_model, "control_period_s": 1.0 / args.rate, "apply_deviation": args.deviation,
            "deviation_length_m": float(args.deviation_length), "deviation_angle_deg": float(args.deviation_angle),
            "end_time_s": tf, "autostart": False, "lockstep_timeout_s": 2.0}


def planner_values(args) -> dict:
    values = {"model": args.model, "use_sim_time": True}
    if args.min_tension is not None:
        values["min_tether_tension_N"] = float(args.min_tension)
    if args.tf is not None:
        values.update(free_tf=False, tf_s=float(args.tf))
    return values


def _to_params(values: dict):
    from rclpy.parameter import Parameter
    return [Parameter(k, value=v) for k, v in values.items()]


class Interrupted(Exception):
    """SIGINT / SIGTERM shut the ROS context down."""


_STOP: list[int] = []  # signals received; checked between spins so the graph stays valid for the bag


def _on_signal(signum, _frame):
    _STOP.append(signum)


def _spin_once(executor):
    if _STOP:
        raise Interrupted(f"interrupted by {signal.Signals(_STOP[0]).name}")
    executor.spin_once(timeout_sec=0.05)


def _spin_until(executor, pred, timeout, what):
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out after {timeout:.0f} s waiting for {what}")
        _spin_once(executor)


def _publish_saved_plan(node, path: Path):
    from trajectory_msgs.msg import JointTrajectory
    from tsr_msgs_py import topics
    from tsr_msgs_py.views import Trajectory

    traj = Trajectory.load(path)
    pub = node.create_publisher(JointTrajectory, topics.TRAJECTORY, topics.TRAJECTORY_QOS)
    pub.publish(traj.to_msg())
    return pub, traj


def _call_trigger(executor, node, service: str, timeout: float) -> tuple[bool, str]:
    from std_srvs.srv import Trigger

    client = node.create_client(Trigger, service)
    _spin_until(executor, lambda: client.service_is_ready(), 30, f"service {service}")
    future = client.call_async(Trigger.Request())
    _spin_until(executor, future.done, timeout, f"{service} to answer")
    res = future.result()
    return res.success, res.message


def run(args) -> dict:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from tsr_msgs_py import topics

    from rclpy.signals import SignalHandlerOptions

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    quiet = args.json
    _STOP.clear()
    previous = {s: signal.signal(s, _on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    executor = SingleThreadedExecutor()
    children: list[subprocess.Popen] = []
    nodes = []
    recorder = None
    try:
        runner = rclpy.create_node("tsr_sil")
        nodes.append(runner)
        mon = Monitor(runner)
        executor.add_node(runner)
        if args.bag:
            from tsr_msgs_py.recorder_node import BagRecorder
            args.bag.parent.mkdir(parents=True, exist_ok=True)
            recorder = BagRecorder("tsr_bag_recorder", str(args.bag), topics=args.bag_topics)
            executor.add_node(recorder)
            nodes.append(recorder)
        ctrl_values = controller_overrides(args.controller, args.schedule, args.rate)
        if args.processes:
            children = start_processes(args, ctrl_values)
        else:
            from .controller_node import ControllerNode
            from tsr_plant.plant_node import PlantNode
            controller = ControllerNode(parameter_overrides=_to_params(ctrl_values))
            plant = PlantNode(parameter_overrides=_to_params(plant_values(args, 1e6)))
            nodes += [controller, plant]
            for n in (controller, plant):
                executor.add_node(n)
            if args.plan is None:
                from tsr_planner.planner_node import PlannerNode
                planner = PlannerNode(parameter_overrides=_to_params(planner_values(args)))
                nodes.append(planner)
                executor.add_node(planner)
        # plan
        t0 = time.monotonic()
        if args.plan is not None:
            _keep, saved = _publish_saved_plan(runner, args.plan)
            mon.plan_info = {k: v for k, v in saved.info.items() if not isinstance(v, (list, dict))}
            _progress(f"using saved plan {args.plan}", quiet)
        else:
            _progress(f"planning on the {args.model} model ...", quiet)
            ok, message = _call_trigger(executor, runner, topics.PLAN_SERVICE, args.timeout)
            if not ok:
                raise RuntimeError(f"planning failed: {message}")
            _progress(f"plan: {message}", quiet)
        _spin_until(executor, lambda: mon.trajectory is not None, 30, "the trajectory")
        tf = float(mon.trajectory.t[-1])
        plan_wall = time.monotonic() - t0
        # configure and start the plant
        if args.processes:
            set_remote_parameters(executor, runner, "/plant", {"end_time_s": tf})
        else:
            plant.set_parameters(_to_params({"end_time_s": tf}))
            _spin_until(executor, lambda: controller.trajectory is not None, 30, "the controller's trajectory")
        _spin_until(executor, lambda: runner.count_publishers(topics.STATE) >= 1
                    and runner.count_publishers(topics.COMMAND) >= 1, 30, "plant and controller")
        recorded = recorder.recorded_topics if recorder is not None else []
        state_subs = 2 + (topics.STATE in recorded)  # controller, monitor, recorder
        command_subs = 1 + (topics.COMMAND in recorded)  # plant, recorder
        _spin_until(executor, lambda: runner.count_subscribers(topics.STATE) >= state_subs
                    and runner.count_subscribers(topics.COMMAND) >= command_subs, 30, "subscribers")
        _progress(f"closed loop to t_f = {tf:.1f} s at {args.rate:g} Hz ({args.plant_model} plant, "
                  f"{args.controller} control)", quiet)
        t1 = time.monotonic()
        ok, message = _call_trigger(executor, runner, topics.PLANT_START_SERVICE, 30)
        if not ok:
            raise RuntimeError(f"plant did not start: {message}")
        last_report = t1
        n_expected = int(round(tf * args.rate)) + 1
        deadline = t1 + args.timeout
        while not (mon.finished and len(mon.states) >= n_expected):
            _spin_once(executor)
            now = time.monotonic()
            if now > deadline:
                raise TimeoutError(f"closed loop did not finish within {args.timeout} s")
            if any(s.message.startswith("diverged") for s in mon.plant_status):
                break
            if not quiet and now - last_report > 2.0:
                last_report = now
                t_sim = mon.states[-1][0] if mon.states else 0.0
                _progress(f"t = {t_sim:7.1f} / {tf:.1f} s", quiet)
        wall = time.monotonic() - t1
        # let the last applied command arrive
        _spin_until(executor, lambda: len(mon.applied) >= len(mon.states) - 1, 5, "the last applied command")
        out = summarize(mon, model.Params().d, wall, args)
        out["plan_wall_s"] = plan_wall
        return out
    finally:
        if recorder is not None:
            from tsr_msgs_py.recorder_node import drain
            drain(executor, recorder)
            recorder.close()  # finalize the bag also after a signal
            _progress(f"bag {args.bag} closed: {sum(recorder.counts().values())} messages", quiet)
        for child in children:
            if child.poll() is None:
                child.send_signal(signal.SIGINT)
        for child in children:
            try:
                child.wait(timeout=10)
            except subprocess.TimeoutExpired:
                child.kill()
        executor.shutdown()
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _ros_args(values: dict) -> list[str]:
    out = ["--ros-args"]
    for k, v in values.items():
        if isinstance(v, bool):
            v = "true" if v else "false"
        out += ["-p", f"{k}:={v}"]
    return out


def executable(package: str, name: str) -> str:
    from ament_index_python.packages import get_package_prefix
    return str(Path(get_package_prefix(package)) / "lib" / package / name)


def start_processes(args, ctrl_values) -> list[subprocess.Popen]:
    procs = []
    specs = [("tsr_plant", "plant_node", plant_values(args, 1e6)),
             ("tsr_controller", "controller_node", ctrl_values)]
    if args.plan is None:
        specs.append(("tsr_planner", "planner_node", planner_values(args)))
    for pkg, exe, values in specs:
        procs.append(subprocess.Popen([executable(pkg, exe), *_ros_args(values)], stdout=subprocess.DEVNULL,
                                      stderr=None if not args.json else subprocess.DEVNULL))
    return procs


def set_remote_parameters(executor, node, target: str, values: dict) -> None:
    from rcl_interfaces.srv import SetParameters

    client = node.create_client(SetParameters, f"{target}/set_parameters")
    _spin_until(executor, client.service_is_ready, 30, f"{target}/set_parameters")
    req = SetParameters.Request(parameters=[p.to_parameter_msg() for p in _to_params(values)])
    fut = client.call_async(req)
    _spin_until(executor, fut.done, 30, f"{target} parameters")
    for r in fut.result().results:
        if not r.successful:
            raise RuntimeError(f"{target} refused parameters {values}: {r.reason}")


def format_summary(s: dict) -> str:
    f = s["fuel"]
    lines = [
        f"plan: {s['plan_model']} model, t_f = {s['tf_s']:.1f} s; plant: {s['plant_model']}; "
        f"controller: {s['controller']} ({s['gain_schedule']} gains); deviation: {s['deviation']}",
        f"final error to capture point: C {s['final_error_C_m'] * 1e3:.1f} mm, B {s['final_error_B_m']:.3f} m",
    ]
    if "max_error_l" in s:
        lines.append(f"tracking error max / rms: l {s['max_error_l']:.4f} / {s['rms_error_l']:.4f} m, "
                     f"theta {s['max_error_theta']:.2e} / {s['rms_error_theta']:.2e} rad, "
                     f"phi {s['max_error_phi']:.2e} / {s['rms_error_phi']:.2e} rad; "
                     f"settled (C within 0.05 m) at {s['settling_time_s']:.1f} s")
    lines.append(f"fuel: F_Bx {f['F_Bx']:.3f}, F_Bz {f['F_Bz']:.3f}, F_M {f['F_M']:.3f}, total {f['total']:.3f} N s;"
                 f" J = {f['J']:.4f} N^2 s")
    sat = ", ".join(f"{k} {v:.1f}%" for k, v in s["saturation_percent"].items())
    clipped = ", ".join(f"{k} {v:.1f}%" for k, v in s["controller_clipped_percent"].items())
    lines.append(f"saturation (applied input on a limit): {sat}; clipped by the controller: {clipped}")
    if s["lockstep_timeouts"] or s["rejected_commands"]:
        lines.append(f"WARNING: {s['lockstep_timeouts']} lockstep timeouts, {s['rejected_commands']} rejected commands")
    lines.append(f"tether tension at C: min {s['min_tether_tension_N']:.4f} N, slack (< 0) {s['slack_percent']:.1f}% "
                 "of the periods")
    lines.append(f"wall {s['wall_s']:.2f} s, real-time factor {s['real_time_factor']:.0f}x, "
                 f"{s['steps_per_s']:.0f} steps/s")
    if s.get("bag"):
        lines.append(f"bag: {s['bag']}")
    return "\n".join(lines)


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.rate <= 0:
        print("tsr-sil: --rate must be > 0", file=sys.stderr)
        return 2
    try:
        summary = run(args)
    except (RuntimeError, TimeoutError) as exc:
        print(json.dumps({"status": "failure", "reason": str(exc)}) if args.json else f"tsr-sil: {exc}",
              file=sys.stdout if args.json else sys.stderr)
        return 1
    except (KeyboardInterrupt, Interrupted):
        print("tsr-sil: interrupted; the bag (if any) is finalized", file=sys.stderr)
        return 130
    summary["status"] = "success"
    print(json.dumps(summary) if args.json else format_summary(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
