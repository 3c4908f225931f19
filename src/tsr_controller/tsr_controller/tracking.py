"""The controller's per-state decision, pure (no ROS): one definition for `controller_node` and `core_loop`.

Given the state x received for simulated time t and the trajectory (or None), `Tracker.decide` returns the
command and the mode:
  waiting        no trajectory yet                       -> safe command
  invalid_state  x non-finite or l outside (0, 1e6) m,   -> safe command
                 or the law gave a non-finite command
  tracking       tau = t - start_time <= t_f: x* = x*(tau), u* = u*(tau + period / 2) (capped at t_f)
  holding_final  tau > t_f: x* = the final planned state, u* = 0
then u = clip(u* - R_d K_PD (x - x*)) (tsr_controller.control_law). Because both the ROS node and the
plain-Python core loop call this, they compute bit-identical commands for identical inputs by construction.

Speed: the reference sampling and the law are evaluated with Python scalars (a 6-vector through numpy costs
~1 us per operation); every expression keeps the operation order of `Trajectory.sample` and
`TrackingController.command`, so the result is bit-identical to them (tests/test_core_loop.py checks it
on random states against the numpy definitions).
"""
from __future__ import annotations

import bisect
import dataclasses
import math

import numpy as np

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


class FastReference:
    """`Trajectory.sample` on Python lists: same arithmetic, same order, bit-identical results."""

    def __init__(self, trajectory):
        self.trajectory = trajectory
        self.t = [float(v) for v in trajectory.t]
        self.x = [tuple(float(v) for v in row) for row in trajectory.x]
        self.u = [tuple(float(v) for v in row) for row in trajectory.u]
        self.xd = None if trajectory.xdot is None else [tuple(float(v) for v in row) for row in trajectory.xdot]
        self.start_time = float(trajectory.start_time)
        self.t_end = self.t[-1]

    def state(self, t: float) -> tuple:
        """x*(t) at trajectory time t (held at the ends)."""
        tt = self.t
        if t <= tt[0]:
            return self.x[0]
        if t >= tt[-1]:
            return self.x[-1]
        k = bisect.bisect_right(tt, t) - 1
        t0 = tt[k]
        h = tt[k + 1] - t0
        s = (t - t0) / h
        xa, xb = self.x[k], self.x[k + 1]
        if self.xd is None:
            a = 1 - s
            return (a * xa[0] + s * xb[0], a * xa[1] + s * xb[1], a * xa[2] + s * xb[2],
                    a * xa[3] + s * xb[3], a * xa[4] + s * xb[4], a * xa[5] + s * xb[5])
        s2, s3 = s**2, s**3
        h00, h10 = 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s
        h01, h11 = -2 * s3 + 3 * s2, s3 - s2
        ha, hb = h10 * h, h11 * h
        da, db = self.xd[k], self.xd[k + 1]
        return (h00 * xa[0] + ha * da[0] + h01 * xb[0] + hb * db[0],
                h00 * xa[1] + ha * da[1] + h01 * xb[1] + hb * db[1],
                h00 * xa[2] + ha * da[2] + h01 * xb[2] + hb * db[2],
                h00 * xa[3] + ha * da[3] + h01 * xb[3] + hb * db[3],
                h00 * xa[4] + ha * da[4] + h01 * xb[4] + hb * db[4],
                h00 * xa[5] + ha * da[5] + h01 * xb[5] + hb * db[5])

    def input(self, t: float) -> tuple:
        """u*(t), linear between samples (held at the ends)."""
        tt = self.t
        if t <= tt[0]:
            return self.u[0]
        if t >= tt[-1]:
            return self.u[-1]
        k = bisect.bisect_right(tt, t) - 1
        t0 = tt[k]
        s = (t - t0) / (tt[k + 1] - t0)
        ua, ub = self.u[k], self.u[k + 1]
        a = 1 - s
        return (a * ua[0] + s * ub[0], a * ua[1] + s * ub[1], a * ua[2] + s * ub[2], a * ua[3] + s * ub[3])


class FastLaw:
    """`TrackingController.command` with Python scalars (bit-identical; see the module doc)."""

    def __init__(self, law: TrackingController):
        self.law = law
        g, p = law.gains, law.params
        self.k_pl, self.k_dl, self.k_pth, self.k_dth = g.k_pl, g.k_dl, g.k_pth, g.k_dth
        self.k_pph, self.k_dph = g.k_pph, g.k_dph
        self.scheduled = law.schedule != "constant"
        self.coordinated = law.mode == "coordinated"
        self.m_B, self.mu, self.d, self.d_M = p.m_B, p.mu, p.d, p.d_M
        self.lower = tuple(float(v) for v in law.lower)
        self.upper = tuple(float(v) for v in law.upper)

    def command(self, x, x_ref, u_ref):
        """(u, u_unsaturated, saturated, error) as tuples."""
        e0, e1, e2, e3, e4, e5 = (x[0] - x_ref[0], x[1] - x_ref[1], x[2] - x_ref[2], x[3] - x_ref[3],
                                  x[4] - x_ref[4], x[5] - x_ref[5])
        l = x[0]
        if self.scheduled:
            inertia = (self.m_B + self.mu * l / 3) * l
            k_pth, k_dth = self.k_pth * inertia, self.k_dth * inertia
        else:
            k_pth, k_dth = self.k_pth, self.k_dth
        v_l = self.k_pl * e0 + self.k_dl * e1
        v_th = k_pth * e2 + k_dth * e3
        v_ph = self.k_pph * e4 + self.k_dph * e5
        s, c = math.sin(x[4] - x[2]), math.cos(x[4] - x[2])
        du3 = -v_ph
        if self.coordinated:
            f_theta, a_l = -v_th, -v_l
            m_star = self.m_B + self.mu * l / 3
            du3 += (c * f_theta * self.d * (self.m_B / m_star - 1) - self.m_B * self.d * s * a_l) / self.d_M
        r0, r1, r2, r3 = u_ref[0] + -v_l, u_ref[1] + -(s * v_th), u_ref[2] + -(-c * v_th), u_ref[3] + du3
        lo, hi = self.lower, self.upper
        # np.clip: NaN propagates (comparisons with NaN are false); otherwise min(max(v, lo), hi)
        u0 = hi[0] if r0 > hi[0] else (lo[0] if r0 < lo[0] else r0)
        u1 = hi[1] if r1 > hi[1] else (lo[1] if r1 < lo[1] else r1)
        u2 = hi[2] if r2 > hi[2] else (lo[2] if r2 < lo[2] else r2)
        u3 = hi[3] if r3 > hi[3] else (lo[3] if r3 < lo[3] else r3)
        return ((u0, u1, u2, u3), (r0, r1, r2, r3), (u0 != r0, u1 != r1, u2 != r2, u3 != r3),
                (e0, e1, e2, e3, e4, e5))


class Tracker:
    """The controller's decision for one state (see the module doc). Pure: no ROS, no clock, no I/O."""

    def __init__(self, law: TrackingController, control_period_s: float, safe_deploy_accel: float = 0.0,
                 trajectory=None):
        self.law = law
        self._fast = FastLaw(law)
        self.control_period_s = float(control_period_s)
        self.safe_deploy_accel = float(safe_deploy_accel)
        self.trajectory = None
        self._ref: FastReference | None = None
        if trajectory is not None:
            self.set_trajectory(trajectory)

    def set_trajectory(self, trajectory, reference: FastReference | None = None) -> None:
        """Track `trajectory` (reference: its FastReference, if already built)."""
        self.trajectory = trajectory
        self._ref = reference if reference is not None and reference.trajectory is trajectory else \
            FastReference(trajectory)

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
        u, _raw, sat, e = self._fast.command(xs, x_ref, u_ref)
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
        u, _raw, sat, _e = self._fast.command(x, x_ref, u_ref)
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
