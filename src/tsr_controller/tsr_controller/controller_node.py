"""ROS 2 shell around the tracking law: state + trajectory in, stamped commands out, diagnostics.

Modes (reported on /diagnostics):
  waiting        no valid trajectory yet          -> safe command
  tracking       u = u* - R_d K_PD (x - x*)
  holding_final  after the trajectory's end       -> PD about the final planned state, u* = 0
  invalid_state  the state message is not valid   -> safe command, stamped with the message's time
  stale          no state for stale_timeout_s     -> safe command (stamped with the last state's time)
The safe command is zero thrust and deploy acceleration `safe_deploy_accel` (0: constant deploy rate).

Parameter `approach` (tether-aware, free-flyer): instead of the chapter's law on /tsr/trajectory the node runs
that approach's own guidance (tsr_controller.approach.navigation, the object the core loop runs): each state is
answered, in lockstep, from the navigation (/tsr/nav/odometry) and deployer (/tsr/deployer/state) readings the
plant published for the same period (it waits for them; it never decides on a timeout). The estimate goes out
on /tsr/estimator/odometry and /tsr/estimator/line_force. A reading that is not valid (NaN, wrong frame, from
the future) is rejected: that period gets the safe command (zero), the problem goes to /diagnostics, and the
estimator starts again from the next valid readings.
"""
from __future__ import annotations

import sys
import time

import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from tsr_msgs_py import topics
from tsr_msgs_py.node_main import spin_node
from tsr_msgs_py.params import declare_parameters
from tsr_msgs_py.views import (DIAG_ERROR, DIAG_OK, DIAG_WARN, Command, State, Trajectory, ValidationError,
                               make_diagnostic_array, make_diagnostic_status, stamp_to_nanoseconds,
                               stamp_to_seconds)
from tsr_plant import model

from .controller_params import PARAMS, controller_from_values, replan_config  # noqa: F401  (the table, ROS-free)
from .tracking import MAX_TETHER_LENGTH_M, Tracker  # noqa: F401  (the per-state decision, shared with core_loop)
from .tracking import TrajectoryVersions
from tsr_planner import receding

_MODE_TEXT = {"tracking": "tracking the trajectory",
              "holding_final": "trajectory ended: holding the final planned state"}
_APPROACH_TEXT = {"tracking": "approach: flying its own guidance to t_f",
                  "holding_final": "after t_f: holding the capture point"}
STALE_CHECK_PERIOD_S = 0.5  # steady-clock period of the stale-state check [s]


class ControllerNode(Node):
    def __init__(self, name: str = "controller", **kwargs):
        super().__init__(name, **kwargs)
        self._values = declare_parameters(self, PARAMS)
        self.law = controller_from_values(self._values)
        self.tracker = self._make_tracker(None)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import JointState
        from trajectory_msgs.msg import JointTrajectory

        self.cmd_pub = self.create_publisher(JointState, topics.COMMAND, topics.COMMAND_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, topics.DIAGNOSTICS_QOS)
        self.create_subscription(JointState, topics.STATE, self._on_state, topics.STATE_QOS)
        self.create_subscription(JointTrajectory, topics.TRAJECTORY, self._on_trajectory, topics.TRAJECTORY_QOS)
        # staleness is judged in wall time: with use_sim_time a stopped /clock must not hide it
        self.create_timer(STALE_CHECK_PERIOD_S, self._check_stale, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._stale_ticks = 0  # checks since the last state: a paused process (no ticks) is not a silent plant
        self.trajectory: Trajectory | None = None
        self.mode = "starting"  # until the first state
        self.last_state_t: float | None = None
        self._last_state_wall = None
        self._last_diag_t = -1e300
        self.commands = 0
        self.saturated = np.zeros(4, dtype=int)
        self.last_error = np.zeros(6)
        self.last_problem = ""
        self.ignored_states = 0  # stamped at or before the last answered state: not answered, reported
        self.trajectories_received = 0
        self._init_versions()
        self.nav_ctrl = None  # an own-guidance approach (parameter approach), else the chapter's tracker
        if self._values["approach"] != "chapter":
            self._init_approach()

    def _on_set_parameters(self, params) -> SetParametersResult:
        proposed = dict(self._values)
        proposed.update({p.name: p.value for p in params})
        try:
            law = controller_from_values(proposed)
        except (ValueError, model.ModelError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        replan_changed = replan_config(proposed) != replan_config(self._values)
        from .approach.navigation import approach_values
        switched = (proposed["approach"] == "chapter") != (self._values["approach"] == "chapter")
        if switched or (self.nav_ctrl is not None and approach_values(proposed) != approach_values(self._values)):
            if switched or self.commands:
                return SetParametersResult(successful=False, reason="approach, approach_tf_s, control_period_s and "
                                           "the physical parameters of an own-guidance approach are set when the "
                                           "node starts (approach: --ros-args -p approach:=...)")
            if self.nav_ctrl is not None:
                try:
                    self.nav_ctrl = self._make_approach(proposed)
                except ValueError as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
        self._values, self.law = proposed, law
        self.tracker = self._make_tracker(self.trajectory)
        if replan_changed:
            self.versions = self._make_versions()
        return SetParametersResult(successful=True)

    def _make_tracker(self, trajectory) -> Tracker:
        return Tracker(self.law, self._values["control_period_s"], self._values["safe_deploy_accel"], trajectory)

    def safe_command(self) -> np.ndarray:
        return self.tracker.safe_command()

    def _on_trajectory(self, msg) -> None:
        if self.versions is not None:
            self._on_trajectory_version(msg)
            return
        try:
            trajectory = Trajectory.from_msg(msg)
            self.tracker.set_trajectory(trajectory)
            self.trajectory = trajectory
        except ValidationError as exc:
            self.last_problem = f"trajectory rejected: {exc}"
            self.get_logger().error(self.last_problem)
            self._diagnose(DIAG_ERROR, self.last_problem, force=True)
            return
        self.trajectories_received += 1
        self.get_logger().info(f"trajectory received: {len(msg.points)} points, {self.trajectory.duration:.1f} s, "
                               f"starting at t={self.trajectory.start_time:.3f} s")
        self._diagnose(DIAG_OK, "trajectory received", force=True)  # runners wait for this before starting

    def _set_mode(self, mode: str, level: int, message: str) -> None:
        if mode != self.mode:
            self.mode = mode
            if level == DIAG_OK:
                self.get_logger().info(f"mode {mode}: {message}")
            else:
                self.get_logger().warning(f"mode {mode}: {message}")
            self._diagnose(level, message, force=True)

    def _on_state(self, msg) -> None:
        self._last_state_wall = time.monotonic()
        self._stale_ticks = 0
        stamp = stamp_to_seconds(msg.header.stamp)
        if self.last_state_t is not None and stamp <= self.last_state_t:
            self._ignore_state(stamp)
            return
        if self.nav_ctrl is not None:
            self.last_state_t = stamp
            self.readings.states.append(msg)
            self._answer_ready()
            return
        try:
            state = State.from_msg(msg)
            problem = self.tracker.check_state(state.x)
            if problem:
                raise ValidationError(problem)
            if self.versions is not None and not self._select_version(msg):
                return  # deferred until the awaited version is settled
            self._track(state)
        except (ValidationError, ArithmeticError) as exc:
            self._invalid(stamp_to_seconds(msg.header.stamp), f"invalid state: {exc}")
        except Exception as exc:  # never let one message take the node down
            self.get_logger().error(f"unexpected error on a state message: {exc!r}")
            self._invalid(stamp_to_seconds(msg.header.stamp), f"error on state: {exc!r}")

    def _ignore_state(self, stamp: float) -> None:
        """A duplicate or a stamp going backwards: the plant has stepped past it, so no answer."""
        self.ignored_states += 1
        self.last_problem = (f"state stamped {stamp:.3f} s is not after the last answered one "
                             f"({self.last_state_t:.3f} s): ignored")
        first = self.ignored_states == 1
        if first or self.ignored_states % 100 == 0:
            self.get_logger().warning(f"{self.last_problem} ({self.ignored_states} so far)")
        self._diagnose(DIAG_WARN, self.last_problem, force=first)

    def _invalid(self, t: float, problem: str) -> None:
        self.last_problem = problem
        self._set_mode("invalid_state", DIAG_ERROR, problem)
        self._diagnose(DIAG_ERROR, problem, force=True)
        self._publish(t, self.safe_command())

    def _track(self, state: State) -> None:
        self.last_state_t = state.t
        decision = self.tracker.decide(state.t, state.x)
        if decision.mode == "waiting":
            self._set_mode("waiting", DIAG_WARN, "no trajectory yet: safe command")
            self._publish(state.t, decision.u)
            return
        if decision.mode == "invalid_state":
            raise ArithmeticError(decision.problem.removeprefix("invalid state: "))
        self._set_mode(decision.mode, DIAG_OK, _MODE_TEXT[decision.mode])
        self.saturated += decision.saturated
        self.last_error = decision.error
        self._publish(state.t, decision.u)
        self._diagnose(DIAG_OK if not decision.saturated.any() else DIAG_WARN, self.mode)

    def _publish(self, t: float, u: np.ndarray) -> None:
        self.commands += 1
        self.cmd_pub.publish(Command(max(t, 0.0), u).to_msg())

    def _check_stale(self) -> None:
        if self._pending is not None or (self.nav_ctrl is not None and self.readings.states):
            return  # deliberately not answering: waiting for a replanned version, or for this period's readings
        if self._last_state_wall is None or self.mode in ("stale", "waiting", "starting"):
            return
        self._stale_ticks += 1
        timeout = self._values["stale_timeout_s"]
        # both the wall time and the checks seen reach the timeout: a stopped or starved process that resumes
        # does not take its own pause for the plant's silence
        if (time.monotonic() - self._last_state_wall > timeout
                and self._stale_ticks * STALE_CHECK_PERIOD_S >= timeout):
            self._set_mode("stale", DIAG_WARN, f"no state for {self._values['stale_timeout_s']} s: safe command")
            self._publish(self.last_state_t or 0.0, self.safe_command())

    def _diagnose(self, level: int, message: str, force: bool = False) -> None:
        t = self.last_state_t or 0.0
        if not force and t - self._last_diag_t < self._values["diagnostics_period_s"]:
            return
        self._last_diag_t = t
        e = self.last_error
        values = {"mode": self.mode, "sim_time_s": t, "commands": self.commands,
                  "error_l_m": float(e[0]), "error_theta_rad": float(e[2]), "error_phi_rad": float(e[4]),
                  "gain_schedule": self.law.schedule, "controller_mode": self.law.mode,
                  "ignored_states": self.ignored_states, "trajectories_received": self.trajectories_received}
        if self.trajectory is not None:
            values["trajectory_start_s"] = self.trajectory.start_time
        for name, n in zip(model.INPUT_NAMES, self.saturated):
            values[f"saturated_steps_{name}"] = int(n)
        if self.last_problem:
            values["last_problem"] = self.last_problem
        if self.nav_ctrl is not None:
            values.update({"approach": self._values["approach"], "rejected_readings": self.nav_ctrl.rejected,
                           "waiting_for": self.readings.waiting() or "nothing"})
        if self.versions is not None:
            c = self.versions.counts
            values.update({"replans_expected": c["expected"], "replans_applied": c["applied"],
                           "replan_failures": c["failed"], "late_replans": c["late"],
                           "discarded_versions": c["discarded"], "deferred_states": self.deferred_states,
                           "deferred_wall_s": self.deferred_wall_s,
                           "active_version_start_s": (self.versions.active_start or 0) * 1e-9})
        self.diag_pub.publish(make_diagnostic_array(t, [make_diagnostic_status("tsr_controller", level, message,
                                                                               values)]))

    # --- trajectory versions (periodic replanning; the decisions are tracking.TrajectoryVersions')
    def _init_versions(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

        self._pending = None  # (state message, awaited target_ns, wall deadline) of a deferred answer
        self.deferred_states = 0
        self.deferred_wall_s = 0.0  # wall time spent deferring answers (the lockstep loop waiting for solves)
        self._pending_since = 0.0
        self.versions = self._make_versions()
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.create_subscription(DiagnosticArray, topics.PLANNER_STATUS, self._on_planner_status, qos)
        self.create_timer(0.02, self._check_wait, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _make_versions(self) -> TrajectoryVersions | None:
        cfg = replan_config(self._values)
        if not cfg.enabled:
            return None
        versions = TrajectoryVersions(receding.ReplanSchedule(cfg))
        if self.trajectory is not None:
            versions.add(self.trajectory, receding.to_ns(self.trajectory.start_time),
                         receding.to_ns(self.trajectory.start_time + self.trajectory.t[-1]))
        return versions

    def _on_trajectory_version(self, msg) -> None:
        try:
            trajectory = Trajectory.from_msg(msg)
        except ValidationError as exc:
            self.last_problem = f"trajectory rejected: {exc}"
            self.get_logger().error(self.last_problem)
            self._diagnose(DIAG_ERROR, self.last_problem, force=True)
            return
        start = receding.trajectory_start_ns(msg)
        if self.versions.add(trajectory, start, receding.trajectory_end_ns(msg)) == "discarded":
            self.last_problem = f"late replan: the version for t={start * 1e-9:.3f} s came after its wait; discarded"
            self._diagnose(DIAG_WARN, self.last_problem, force=True)
        elif self.trajectory is None:  # the first one: the node counts as having a trajectory
            self.trajectory = trajectory
            self.tracker.set_trajectory(trajectory)
        self.get_logger().info(f"trajectory version received: {len(msg.points)} points, "
                               f"starting at t={start * 1e-9:.3f} s")
        self._resume()

    def _on_planner_status(self, msg) -> None:
        from tsr_msgs_py.views import diagnostic_values
        for status in msg.status:
            v = diagnostic_values(status)
            if self.versions is None or v.get("request") != receding.REQUEST or v.get("status") != "failure":
                continue
            try:
                target = int(v["target_time_ns"])
            except (KeyError, ValueError):
                continue
            self.versions.fail(target, v.get("reason", ""))
            active = (self.versions.active_start or 0) * 1e-9
            self.last_problem = (f"replan for t={target * 1e-9:.3f} s failed: {v.get('reason', '')}; keeping the "
                                 f"version from t={active:.3f} s")
            self.get_logger().warning(self.last_problem)
            self._diagnose(DIAG_WARN, self.last_problem, force=True)
        self._resume()

    def _select_version(self, msg) -> bool:
        """Switch the tracker to the version for this state; False if the answer is deferred (kept pending)."""
        t_ns = stamp_to_nanoseconds(msg.header.stamp)
        sel = self.versions.on_state(t_ns)
        if sel.action == "wait":
            if self._pending is None or self._pending[0] is not msg:
                self.deferred_states += 1
                self._pending_since = time.monotonic()
            same = self._pending is not None and self._pending[1] == sel.target_ns
            deadline = self._pending[2] if same else time.monotonic() + self._values["replan_wait_s"]
            self._pending = (msg, sel.target_ns, deadline)
            return False
        if self._pending is not None:
            self.deferred_wall_s += time.monotonic() - self._pending_since
        self._pending = None
        if sel.trajectory is not None and sel.trajectory is not self.tracker.trajectory:
            self.tracker.set_trajectory(sel.trajectory)
            self.trajectory = sel.trajectory
        return True

    def _resume(self) -> None:
        """Answer a deferred state if its awaited version is settled now."""
        if self._pending is not None:
            self._on_state(self._pending[0])

    def _check_wait(self) -> None:
        if self._pending is None or time.monotonic() < self._pending[2]:
            return
        target = self._pending[1]
        self.versions.give_up(target)
        active = (self.versions.active_start or 0) * 1e-9
        self.last_problem = (f"late replan: no version for t={target * 1e-9:.3f} s within replan_wait_s "
                             f"{self._values['replan_wait_s']:g} s; keeping the version from t={active:.3f} s")
        self.get_logger().warning(self.last_problem)
        self._diagnose(DIAG_WARN, self.last_problem, force=True)
        self._resume()

    # --- an own-guidance approach (parameter approach): lockstep on the navigation and deployer readings
    def _make_approach(self, values: dict):
        from .approach import navigation
        return navigation.from_values(values["approach"], values)

    def _init_approach(self) -> None:
        from geometry_msgs.msg import WrenchStamped
        from nav_msgs.msg import Odometry
        from sensor_msgs.msg import JointState

        from .approach.navigation import ReadingQueue

        self.nav_ctrl = self._make_approach(self._values)  # the guidance is planned here, before the flight
        self.readings = ReadingQueue()
        self.create_subscription(Odometry, topics.NAV_ODOMETRY, self._on_nav, topics.STATE_QOS)
        self.create_subscription(JointState, topics.DEPLOYER_STATE, self._on_deployer, topics.STATE_QOS)
        self.estimate_pub = self.create_publisher(Odometry, topics.ESTIMATE_ODOMETRY, topics.STATE_QOS)
        self.force_pub = self.create_publisher(WrenchStamped, topics.LINE_FORCE_ESTIMATE, topics.STATE_QOS)
        self.get_logger().info(f"approach {self._values['approach']}: own guidance to t_f = "
                               f"{self._values['approach_tf_s']:g} s, lockstep on the navigation readings")

    def _on_nav(self, msg) -> None:
        from tsr_msgs_py.nav_views import Odometry
        from tsr_plant.navigation import NavReading
        try:
            od = Odometry.from_msg(msg)  # its time only checked: the reading's time is its stamp in ns
            entry = NavReading(stamp_to_nanoseconds(msg.header.stamp) * 1e-9, od.r_C, od.v_C, od.phi, od.phi_dot)
        except (ValidationError, model.ModelError) as exc:
            entry = f"navigation reading rejected: {exc}"
        self.readings.nav.append(entry)
        self._answer_ready()

    def _on_deployer(self, msg) -> None:
        from tsr_msgs_py.nav_views import DeployerState
        from tsr_plant.navigation import DeployerReading
        try:
            d = DeployerState.from_msg(msg)
            entry = DeployerReading(stamp_to_nanoseconds(msg.header.stamp) * 1e-9, d.l0, d.l0_dot, d.tension_P)
        except (ValidationError, model.ModelError) as exc:
            entry = f"deployer reading rejected: {exc}"
        self.readings.deployer.append(entry)
        self._answer_ready()

    def _answer_ready(self) -> None:
        """Answer every state whose period's readings are all here (the k-th of each stream, in order)."""
        from .approach.navigation import check_reading_time

        while self.readings.ready():
            msg, nav, dep = self.readings.pop()
            t_ns = stamp_to_nanoseconds(msg.header.stamp)
            t = stamp_to_seconds(msg.header.stamp)
            problems = [e for e in (nav, dep) if isinstance(e, str)]
            if not problems:
                period = self._values["control_period_s"]
                problems = [p for p in (check_reading_time("navigation", nav.t_s, t_ns * 1e-9, period),
                                        check_reading_time("deployer", dep.t_s, t_ns * 1e-9, period)) if p]
            try:
                if problems:
                    raise ValidationError("; ".join(problems))
                u = self.nav_ctrl.command(t_ns, nav, dep)
            except (ValidationError, ArithmeticError, ValueError) as exc:  # ModelError is a ValueError
                self._reject_period(t_ns, t, str(exc))
                continue
            except Exception as exc:  # never let one message take the node down
                self.get_logger().error(f"unexpected error answering t={t:.3f} s: {exc!r}")
                self._reject_period(t_ns, t, f"error: {exc!r}")
                continue
            mode = self.nav_ctrl.mode
            if mode == "invalid_state":
                self._set_mode(mode, DIAG_ERROR, f"approach inputs unusable at t={t:.3f} s: safe command")
            else:
                self._set_mode(mode, DIAG_OK, _APPROACH_TEXT.get(mode, mode))
            self._publish(t, np.asarray(u, dtype=float))
            self._publish_estimate(t)
            self._diagnose(DIAG_OK if mode != "invalid_state" else DIAG_ERROR, self.mode)

    def _reject_period(self, t_ns: int, t: float, problem: str) -> None:
        self.last_problem = f"t={t:.3f} s: {problem}; safe command"
        self.get_logger().warning(self.last_problem)
        self._set_mode("invalid_state", DIAG_ERROR, self.last_problem)
        self._diagnose(DIAG_ERROR, self.last_problem, force=True)
        self._publish(t, np.asarray(self.nav_ctrl.reject(t_ns), dtype=float))

    def _publish_estimate(self, t: float) -> None:
        """The estimator's C, attitude and line force at C for this period, every period (published only while
        matched, a recorder would miss the first ones: the match comes after the first answers)."""
        est = self.nav_ctrl.estimate
        if est is None:
            return
        from tsr_msgs_py.nav_views import LineForce, Odometry
        self.estimate_pub.publish(Odometry(t, est.r_C, est.v_C, est.phi, est.phi_dot).to_msg())
        self.force_pub.publish(LineForce(t, est.force_C).to_msg())


def main(argv=None) -> int:
    return spin_node(ControllerNode, "controller_node", (ValueError, model.ModelError), argv, events=True)


if __name__ == "__main__":
    sys.exit(main())
