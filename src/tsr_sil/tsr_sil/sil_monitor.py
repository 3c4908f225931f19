"""What `tsr-sil` watches on the graph: the lockstep streams keyed by stamp, plan and plant status.

Every listener validates without letting a bad message escape: an invalid, duplicate, off-grid or
backwards-stamped sample is counted (with its last reason) and ignored, never fatal. Samples are
kept by their period index k (stamp = k * control period), so extra messages never count as steps.
"""
from __future__ import annotations

import numpy as np

from tsr_msgs_py.metrics import json_safe  # noqa: F401  (strict JSON of the summary: NaN -> null)

# stamps within this of the grid count as on it (seconds_to_stamp rounds to the nanosecond)
GRID_TOLERANCE_NS = 1000


class IncompleteStreams(RuntimeError):
    """The monitor lacks samples of the run: a summary would describe part of it."""


class StampedStream:
    """First valid sample per period index k of one lockstep stream, with the counts of what was ignored."""

    def __init__(self, period_ns: int):
        self.period_ns = int(period_ns)
        self.by_k: dict[int, np.ndarray] = {}
        self.last_k = -1
        self.ignored = {"invalid": 0, "duplicate": 0, "backwards": 0, "off_grid": 0}
        self.last_problem = ""

    def reject(self, kind: str, problem: str) -> None:
        self.ignored[kind] += 1
        self.last_problem = problem

    def add(self, stamp_ns: int, row: np.ndarray) -> bool:
        half = self.period_ns // 2
        k, rem = divmod(stamp_ns + half, self.period_ns)
        if abs(rem - half) > GRID_TOLERANCE_NS:
            self.reject("off_grid", f"stamp {stamp_ns * 1e-9:.9f} s is not on the {self.period_ns * 1e-9:g} s grid")
            return False
        if k in self.by_k:
            self.reject("duplicate", f"second sample stamped {stamp_ns * 1e-9:.3f} s")
            return False
        if k < self.last_k:
            self.reject("backwards", f"stamp {stamp_ns * 1e-9:.3f} s after {self.last_k * self.period_ns * 1e-9:.3f} s")
            return False
        self.by_k[k] = row
        self.last_k = k
        return True

    def __len__(self) -> int:
        return len(self.by_k)

    def missing(self, up_to_k: int) -> int:
        """Periods 0..up_to_k without a sample."""
        return sum(1 for k in range(up_to_k + 1) if k not in self.by_k)

    @property
    def total_ignored(self) -> int:
        return sum(self.ignored.values())


class Monitor:
    """Collects states, applied inputs, the trajectory and the status topics from the graph."""

    def __init__(self, node, period_s: float, truth: bool = False):
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import JointState
        from trajectory_msgs.msg import JointTrajectory
        from tsr_msgs_py import topics

        self.period_ns = int(round(period_s * 1e9))
        self.states = StampedStream(self.period_ns)
        self.applied = StampedStream(self.period_ns)
        self.trajectory = None
        self.trajectory_msg = None
        self.first_trajectory_msg = None  # the plan (what the runner re-serves), whatever replans follow
        self.versions: dict[int, object] = {}  # start stamp [ns] -> trajectory (periodic replanning)
        self.replans: list[dict] = []  # periodic replan statuses (request periodic_replan), in order
        self.rejected_trajectories = 0
        self.last_trajectory_problem = ""
        self.plant_status: list = []
        self.plan_info: dict = {}
        self.diagnostics: dict[str, dict] = {}  # last values per status name (tsr_plant, tsr_controller)
        self.listener_errors = 0  # anything else a listener caught (never raised into the executor)
        self.end_time_s: float | None = None  # the run's t_f once known: the plant's end must match it
        self._finished_cache: tuple = (None, False)
        # as deep as the publishers' history: a runner stalled for a while catches up without loss
        node.create_subscription(JointState, topics.STATE, self._on_state, topics.STATE_QOS)
        node.create_subscription(JointState, topics.APPLIED_COMMAND, self._on_applied, topics.COMMAND_QOS)
        # with a non-ideal sensor /tsr/state is a measurement: the metrics take the truth
        self.truth = StampedStream(self.period_ns) if truth else None
        if truth:
            node.create_subscription(JointState, topics.TRUTH_STATE, self._on_truth, topics.STATE_QOS)
        node.create_subscription(JointTrajectory, topics.TRAJECTORY, self._on_traj, topics.TRAJECTORY_QOS)
        node.create_subscription(DiagnosticArray, topics.PLANT_STATUS, self._guard(self._on_plant_status),
                                 topics.STATUS_QOS)
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        status_qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                                durability=DurabilityPolicy.TRANSIENT_LOCAL)  # one status per replan: keep them
        node.create_subscription(DiagnosticArray, topics.PLANNER_STATUS, self._guard(self._on_plan_status),
                                 status_qos)
        node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self._guard(self._on_diagnostics), 1000)
        self._logger = node.get_logger()

    def _guard(self, callback):
        def guarded(msg):
            try:
                callback(msg)
            except Exception as exc:  # a listener must never take the runner down
                self.listener_errors += 1
                self._logger.warning(f"ignored a message: {exc!r}")
        return guarded

    def _on_plant_status(self, msg):
        self.plant_status.extend(msg.status)

    def _on_diagnostics(self, msg):
        from tsr_msgs_py.views import diagnostic_values
        for status in msg.status:
            self.diagnostics[status.name] = diagnostic_values(status)

    def _on_plan_status(self, msg):
        from tsr_msgs_py.views import diagnostic_values
        for status in msg.status:
            values = diagnostic_values(status)
            if values.get("request") == "periodic_replan":
                self.replans.append(values)
            else:
                self.plan_info = values

    def _on_stamped(self, stream: StampedStream, msg, parse, what: str):
        from tsr_msgs_py.views import ValidationError, stamp_to_nanoseconds
        try:
            sample = parse(msg)
            row = np.concatenate([[sample.t], sample.x if hasattr(sample, "x") else sample.u])
            stream.add(stamp_to_nanoseconds(msg.header.stamp), row)
        except (ValidationError, ValueError, TypeError, AttributeError, OverflowError) as exc:
            stream.reject("invalid", f"{what}: {exc}")

    def _on_state(self, msg):
        from tsr_msgs_py.views import State
        self._on_stamped(self.states, msg, State.from_msg, "state")

    def _on_truth(self, msg):
        from tsr_msgs_py.views import State
        self._on_stamped(self.truth, msg, State.from_msg, "true state")

    def _on_applied(self, msg):
        from tsr_msgs_py.views import Command
        self._on_stamped(self.applied, msg, Command.from_msg, "applied command")

    def _on_traj(self, msg):
        from tsr_msgs_py.views import Trajectory
        try:
            self.trajectory = Trajectory.from_msg(msg)
            self.trajectory_msg = msg
            if self.first_trajectory_msg is None:
                self.first_trajectory_msg = msg
            from tsr_msgs_py.views import stamp_to_nanoseconds
            self.versions[stamp_to_nanoseconds(msg.header.stamp)] = self.trajectory
        except Exception as exc:
            self.rejected_trajectories += 1
            self.last_trajectory_problem = str(exc)
            self._logger.warning(f"trajectory rejected: {exc}")

    @property
    def finished(self) -> bool:
        """The plant reported its end: diverged, or finished at our end time (a latched "finished" of
        another run's plant, seen on a shared domain, does not count). Asked every spin: cached."""
        key = (len(self.plant_status), self.end_time_s)
        if self._finished_cache[0] != key:
            self._finished_cache = (key, self._ended())
        return self._finished_cache[1]

    def _ended(self) -> bool:
        from tsr_msgs_py.views import diagnostic_values
        for s in self.plant_status:
            if s.message.startswith(("diverged", "stalled")):
                return True
            if s.message.startswith("finished"):
                if self.end_time_s is None:
                    return True
                try:
                    t_end = float(diagnostic_values(s).get("sim_time_s", "nan"))
                except ValueError:
                    continue
                if abs(t_end - self.end_time_s) <= 0.5 * self.period_ns * 1e-9:
                    return True
        return False

    def final_plant_values(self) -> dict:
        """Values of the plant's terminal status (finished / diverged / stalled), or {}."""
        from tsr_msgs_py.views import diagnostic_values
        for status in reversed(self.plant_status):
            if status.message.startswith(("finished", "diverged", "stalled")):
                return diagnostic_values(status)
        return {}

    @property
    def diverged(self) -> str:
        return next((s.message for s in self.plant_status if s.message.startswith("diverged")), "")

    @property
    def stalled(self) -> str:
        """The plant's "stalled: ..." status (no command within its lockstep timeout: the run failed), or ""."""
        return next((s.message for s in self.plant_status if s.message.startswith("stalled")), "")

    def end_k(self) -> int:
        """Period index of the plant's last state (from its terminal status), or -1 before it ended."""
        if not self.finished:
            return -1
        try:
            t_end = float(self.final_plant_values().get("sim_time_s", "nan"))
        except ValueError:
            return -1
        return int(round(t_end * 1e9 / self.period_ns)) if np.isfinite(t_end) else -1

    def streams_missing(self, end_k: int) -> dict[str, int]:
        """Samples still missing for a complete run ending at period end_k: states (and true states when
        recorded) 0..end_k, applied commands 0..end_k-1. All zero: the summary may be computed."""
        out = {"states": self.states.missing(end_k), "applied": self.applied.missing(end_k - 1)}
        if self.truth is not None:
            out["true_states"] = self.truth.missing(end_k)
        return out

    def received(self) -> int:
        """Lockstep samples received so far (progress while waiting for the end of the streams)."""
        return len(self.states) + len(self.applied) + (len(self.truth) if self.truth is not None else 0)

    def latest_state_time(self) -> float:
        return self.states.last_k * self.period_ns * 1e-9 if self.states.last_k >= 0 else 0.0

    def aligned(self) -> tuple[np.ndarray, np.ndarray]:
        """States at k = 0..K and the inputs applied over [t_k, t_k+1), on the periods where both exist."""
        source = self.truth if self.truth is not None and len(self.truth) else self.states
        ks = sorted(source.by_k)
        states = np.array([source.by_k[k] for k in ks])
        last = ks[-1] if ks else -1
        rows = [k for k in ks if k < last and k in self.applied.by_k]
        applied = np.array([self.applied.by_k[k] for k in rows]) if rows else np.zeros((0, 5))
        return states, applied


def stream_report(mon: Monitor, expected_k: int) -> dict:
    """What arrived of the lockstep streams and what was ignored (the summary's `stream`)."""
    return {
        "states_received": len(mon.states), "applied_received": len(mon.applied),
        "states_missing": mon.states.missing(expected_k) if expected_k >= 0 else None,
        "states_ignored": dict(mon.states.ignored), "applied_ignored": dict(mon.applied.ignored),
        "last_ignored_reason": mon.states.last_problem or mon.applied.last_problem,
        "trajectories_rejected": mon.rejected_trajectories, "listener_errors": mon.listener_errors,
    }
