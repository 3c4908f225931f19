"""The controller's per-state decision, pure (no ROS): one definition for `controller_node` and the core loop.

Given the state x received for simulated time t and the trajectory (or None), `Tracker.decide` returns the
command and the mode:
  waiting        no trajectory yet                       -> safe command
  invalid_state  x non-finite or l outside (0, 1e6) m,   -> safe command
                 or the law gave a non-finite command
  tracking       tau = t - start_time <= t_f: x* = x*(tau), u* = u*(tau + period / 2) (capped at t_f)
  holding_final  tau > t_f: x* = the final planned state, u* = 0
then u = clip(u* - R_d K_PD (x - x*)) (tsr_controller.control_law). The reference is sampled by the trajectory's
own `Sampler` (tsr_msgs_py.views) and the law is `TrackingController.command_tuple`: one implementation each,
on Python floats, so the ROS node and the plain-Python core loop compute bit-identical commands.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from tsr_msgs_py.views import Sampler

from .control_law import TrackingController

MAX_TETHER_LENGTH_M = 1e6  # a state beyond this is not a TSR state: safe command
ZERO_U = (0.0, 0.0, 0.0, 0.0)


@dataclasses.dataclass
class Decision:
    """What the controller does for one state."""

    u: np.ndarray  # command (4,)
    mode: str  # waiting | tracking | holding_final | invalid_state
    saturated: np.ndarray | None = None  # bool (4,), None for a safe command
    error: np.ndarray | None = None  # x - x* (6,), None for a safe command
    x_ref: tuple | None = None  # x* used (6,)
    problem: str = ""  # why a safe command (invalid_state)


class Tracker:
    """The controller's decision for one state (see the module doc). Pure: no ROS, no clock, no I/O."""

    def __init__(self, law: TrackingController, control_period_s: float, safe_deploy_accel: float = 0.0,
                 trajectory=None):
        self.law = law
        self._command = law.command_tuple
        self.control_period_s = float(control_period_s)
        self.safe_deploy_accel = float(safe_deploy_accel)
        self.trajectory = None
        self._ref: Sampler | None = None
        if trajectory is not None:
            self.set_trajectory(trajectory)

    def set_trajectory(self, trajectory) -> None:
        """Track `trajectory` (a tsr_msgs_py.views.Trajectory; its sampler is built once per trajectory)."""
        self.trajectory = trajectory
        self._ref = trajectory.sampler if hasattr(trajectory, "sampler") else Sampler(trajectory)

    def safe_command(self) -> np.ndarray:
        return np.array([self.safe_deploy_accel, 0.0, 0.0, 0.0])

    def reference(self, t: float):
        """(mode, x*, u*) for state time t; requires a trajectory."""
        ref = self._ref
        tau = t - ref.start_time
        if tau > ref.t_end:
            return "holding_final", ref.x[-1], ZERO_U
        # u* at the middle of the hold period: second-order accurate zero-order hold
        return "tracking", ref.state(tau), ref.input(min(tau + 0.5 * self.control_period_s, ref.t_end))

    @staticmethod
    def check_state(x) -> str:
        """Why x is not a TSR state ('' if it is)."""
        if len(x) != 6:
            return f"state: expected 6 values, got {len(x)}"
        bad = [i for i in range(6) if not math.isfinite(x[i])]
        if bad:
            return f"state: non-finite value(s) at index {bad}"
        if not 0.0 < x[0] < MAX_TETHER_LENGTH_M:
            return f"state: tether length {x[0]} m outside (0, {MAX_TETHER_LENGTH_M:g}) m"
        return ""

    def decide(self, t: float, x) -> Decision:
        problem = self.check_state(x)
        if problem:
            return Decision(self.safe_command(), "invalid_state", problem=f"invalid state: {problem}")
        if self._ref is None:
            return Decision(self.safe_command(), "waiting")
        xs = tuple(float(v) for v in x)
        mode, x_ref, u_ref = self.reference(t)
        u, _raw, sat, e = self._command(xs, x_ref, u_ref)
        if not all(math.isfinite(v) for v in u):
            return Decision(self.safe_command(), "invalid_state",
                            problem=f"invalid state: non-finite command {list(u)} for state {list(xs)}")
        return Decision(np.array(u), mode, np.array(sat), np.array(e), x_ref)

    def decide_fast(self, t: float, x: tuple):
        """The hot path of the core loop: (u tuple, mode, saturated tuple, x* tuple), no arrays.

        Same decision as `decide` (which the node uses); x must be a tuple of 6 floats."""
        l = x[0]
        # fast validity test: finite (x - x == 0 is false for inf and nan) and 0 < l < max
        if (self._ref is None or not 0.0 < l < MAX_TETHER_LENGTH_M
                or (x[1] - x[1]) + (x[2] - x[2]) + (x[3] - x[3]) + (x[4] - x[4]) + (x[5] - x[5]) != 0.0):
            mode = "invalid_state" if self.check_state(x) else "waiting"
            return (self.safe_deploy_accel, 0.0, 0.0, 0.0), mode, None, None
        mode, x_ref, u_ref = self.reference(t)
        u, _raw, sat, _e = self._command(x, x_ref, u_ref)
        if not (math.isfinite(u[0]) and math.isfinite(u[1]) and math.isfinite(u[2]) and math.isfinite(u[3])):
            return (self.safe_deploy_accel, 0.0, 0.0, 0.0), "invalid_state", None, None
        return u, mode, sat, x_ref


def stamp_time(t_ns: int) -> float:
    """The float a state stamped t_ns has at the receiver: views.stamp_to_seconds(seconds_to_stamp(...))."""
    return (t_ns // 1_000_000_000) + (t_ns % 1_000_000_000) * 1e-9


# --------------------------------------------------------------------------------------------- replanning
@dataclasses.dataclass
class Selection:
    """What the controller does with a state when trajectories are versioned (`TrajectoryVersions.on_state`)."""

    action: str  # "answer": track `trajectory`; "wait": defer the answer until version `target_ns` is settled
    trajectory: object | None = None  # the version that applies (None: no trajectory yet)
    start_ns: int | None = None  # its start stamp
    target_ns: int | None = None  # wait: the version awaited
    switched: bool = False  # the version differs from the previous state's


class TrajectoryVersions:
    """Trajectory versions by start stamp, and the lockstep wait for periodic replans (pure: no ROS, no clock).

    For a state at t the version that applies is the one with the latest start <= t (ties: the last received).
    With a schedule (tsr_planner.receding.ReplanSchedule, the planner's own trigger rule evaluated on the same
    state stream) each due replan k announces a version starting at its target s_k. A state at t >= s_k while
    version s_k has neither arrived nor been declared failed is answered only when it is settled: `on_state`
    returns "wait", the caller keeps the state and asks again after `add` / `fail` / `give_up` (late: the wait
    budget ran out; the version is then discarded if it still comes). So which version answers which state does
    not depend on how long a solve takes, and lockstep runs stay bit-identical.
    """

    def __init__(self, schedule=None):
        self.schedule = schedule
        self.versions: list[tuple[int, int, object]] = []  # (start_ns, seq, trajectory), sorted
        self.end_ns: dict[int, int] = {}  # start_ns -> end stamp of that version
        self._seq = 0
        self.pending: dict[int, int] = {}  # target_ns -> replan index, awaited
        self.failed: dict[int, str] = {}  # target_ns -> reason (failure announced)
        self.late: set[int] = set()  # targets given up on: their versions are discarded
        self.arrived: set[int] = set()  # version starts received
        self.active_start: int | None = None
        self._last_t_ns: int | None = None
        self.counts = {"expected": 0, "applied": 0, "failed": 0, "late": 0, "discarded": 0}

    # --- inputs
    def add(self, trajectory, start_ns: int, end_ns: int) -> str:
        """A version arrived: 'accepted', or 'discarded' (given up on as late, or its start already passed while
        it was awaited)."""
        if start_ns in self.late:
            self.counts["discarded"] += 1
            return "discarded"
        self._seq += 1
        self.versions.append((start_ns, self._seq, trajectory))
        self.versions.sort(key=lambda v: (v[0], v[1]))
        self.end_ns[start_ns] = end_ns
        self.arrived.add(start_ns)
        if self.pending.pop(start_ns, None) is not None:
            self.counts["applied"] += 1
        return "accepted"

    def fail(self, target_ns: int, reason: str) -> bool:
        """The planner announced that the version for target_ns will not come; True if it was awaited."""
        self.failed[target_ns] = reason
        if self.pending.pop(target_ns, None) is not None:
            self.counts["failed"] += 1
            return True
        return False

    def give_up(self, target_ns: int) -> None:
        """The wait for target_ns ran out: answer with the current version; discard the late one if it comes."""
        if self.pending.pop(target_ns, None) is not None:
            self.counts["late"] += 1
            self.late.add(target_ns)

    # --- the decision
    def _select(self, t_ns: int):
        best = None
        for v in self.versions:
            if v[0] <= t_ns:
                best = v
            else:
                break
        return best

    def capture_ns(self, t_ns: int) -> int | None:
        v = self._select(t_ns)
        return None if v is None else self.end_ns[v[0]]

    def on_state(self, t_ns: int) -> Selection:
        """The selection for a state stamped t_ns. Call once per state; a waiting state may be asked again."""
        if self.schedule is not None and t_ns != self._last_t_ns:
            self._last_t_ns = t_ns
            trig = self.schedule.on_state(t_ns, self.capture_ns(t_ns))
            if trig is not None and trig.due:
                self.counts["expected"] += 1
                if trig.target_ns in self.arrived:
                    self.counts["applied"] += 1
                elif trig.target_ns in self.failed:
                    self.counts["failed"] += 1
                else:
                    self.pending[trig.target_ns] = trig.index
        awaited = [s for s in self.pending if s <= t_ns]
        if awaited:
            return Selection("wait", target_ns=min(awaited))
        v = self._select(t_ns)
        if v is None:
            return Selection("answer")
        switched = self.active_start is not None and v[0] != self.active_start
        self.active_start = v[0]
        # versions that can no longer apply (an older start than the active one) are dropped
        self.versions = [w for w in self.versions if w[0] >= v[0]]
        return Selection("answer", v[2], v[0], switched=switched)
