"""Receding-horizon replanning: the schedule shared by planner and controller, and the published tail (pure).

Who replans: the planner node, on its own trigger (parameters `replan_period_s` S, `replan_latency_s` L,
`replan_min_horizon_s` H), from the states it receives on /tsr/state. The controller evaluates the same rule
on the same stream, so it knows which trajectory versions to expect without any extra message.

The rule (`ReplanSchedule`, integer nanoseconds, so both sides agree exactly):
  replan k (k = 1, 2, ...) is triggered by the first state with stamp t >= k S;
  its trajectory version starts (applies) at the target time s = t + L, the compute delay: it is solved from the
  measured x(t) with time origin t, to the same capture time t_f, and published as the tail from s
  (header stamp s, time_from_start re-based to s, last point exactly at t_f);
  it is due only if the remaining horizon t_f - s >= H; the first replan that is not due ends replanning for good
  (the horizon only shrinks): close to t_f the OCP is poorly posed (fixed terminal state, bounded deploy rate).
One state triggers at most one replan (a gap of several periods in the stream skips the missed ones).
Here L < S, so version k starts before replan k + 1 is triggered.
"""
from __future__ import annotations

import dataclasses

import numpy as np

NS = 1_000_000_000
REQUEST = "periodic_replan"  # the `request` value of periodic replans on /tsr/planner/status
DEFAULT_MIN_HORIZON_S = 20.0


def to_ns(seconds: float) -> int:
    return int(round(float(seconds) * 1e9))


@dataclasses.dataclass(frozen=True)
class ReplanConfig:
    """Period S (0: off), latency L (0 <= L < S) and minimum remaining horizon H, in seconds."""

    period_s: float = 0.0
    latency_s: float = 0.0
    min_horizon_s: float = DEFAULT_MIN_HORIZON_S

    def __post_init__(self):
        reason = self.problem()
        if reason:
            raise ValueError(reason)

    def problem(self) -> str:
        p, lat, h = float(self.period_s), float(self.latency_s), float(self.min_horizon_s)
        if not (np.isfinite(p) and p >= 0):
            return f"replan_period_s={p:g} must be >= 0 (0: no replanning)"
        if not (np.isfinite(lat) and lat >= 0):
            return f"replan_latency_s={lat:g} must be >= 0"
        if p > 0 and lat >= p:
            return f"replan_latency_s={lat:g} must be below replan_period_s={p:g}"
        if not (np.isfinite(h) and h > 0):
            return f"replan_min_horizon_s={h:g} must be > 0"
        return ""

    @property
    def enabled(self) -> bool:
        return self.period_s > 0

    @property
    def period_ns(self) -> int:
        return to_ns(self.period_s)

    @property
    def latency_ns(self) -> int:
        return to_ns(self.latency_s)

    @property
    def min_horizon_ns(self) -> int:
        return to_ns(self.min_horizon_s)


@dataclasses.dataclass(frozen=True)
class Trigger:
    index: int  # k
    trigger_ns: int  # stamp of the state that triggered it (the solve's initial state and time origin)
    target_ns: int  # when its trajectory version starts
    due: bool  # False: remaining horizon too short, replanning ends here
    horizon_s: float  # t_f - target


class ReplanSchedule:
    """The trigger rule of the module doc, fed state stamps in order."""

    def __init__(self, config: ReplanConfig):
        self.config = config
        self.next_index = 1
        self.stopped = not config.enabled

    def on_state(self, t_ns: int, capture_ns: int | None) -> Trigger | None:
        """The replan this state triggers (due or not), or None. capture_ns: t_f of the active plan."""
        cfg = self.config
        if self.stopped or capture_ns is None or t_ns < self.next_index * cfg.period_ns:
            return None
        k = self.next_index
        self.next_index = t_ns // cfg.period_ns + 1
        target = t_ns + cfg.latency_ns
        horizon = capture_ns - target
        due = horizon >= cfg.min_horizon_ns
        if not due:
            self.stopped = True
        return Trigger(k, t_ns, target, due, horizon / NS)


def tail_trajectory(result, trigger_ns: int, target_ns: int, capture_ns: int, dt: float, info=None):
    """The published version of a replan solved from the state at trigger_ns (the result's t = 0): the solution from
    target_ns on, re-based (t = 0 at target_ns, header stamp target_ns), resampled like PlanResult.dense (every dt s
    plus the nodes; dt <= 0: the nodes), ending exactly at capture_ns. A views.Trajectory."""
    from .solution import _trajectory

    lat = (target_ns - trigger_ns) / NS
    dur = (capture_ns - target_ns) / NS
    if not dur > 0:
        raise ValueError(f"no horizon left after the target time ({dur:g} s)")
    sol, cfg = result.solution, result.config
    grid = result.dense(dt).t if dt > 0 else result.trajectory.t
    grid = grid[(grid > lat + 1e-6) & (grid < lat + dur - 1e-6)]
    grid = np.concatenate([[lat], grid, [min(lat + dur, sol.tf)]])
    X, U = sol.evaluate(grid)
    U = np.clip(U, cfg.input_lower, cfg.input_upper)
    t = grid - lat
    t[0], t[-1] = 0.0, dur
    meta = dict(info or {})
    meta.update({"replan_trigger_ns": int(trigger_ns), "replan_target_ns": int(target_ns)})
    return _trajectory(t, X, U, cfg, meta, target_ns / NS)


def trajectory_end_ns(msg) -> int:
    """Simulated time of the last point of a JointTrajectory message [ns] (header stamp + last time_from_start)."""
    s, d = msg.header.stamp, msg.points[-1].time_from_start
    return s.sec * NS + s.nanosec + d.sec * NS + d.nanosec


def trajectory_start_ns(msg) -> int:
    s = msg.header.stamp
    return s.sec * NS + s.nanosec


def percentile(values, q: float) -> float | None:
    """q-th percentile (linear interpolation, numpy's default) or None for no values."""
    return float(np.percentile(np.asarray(values, dtype=float), q)) if len(values) else None


def initial_state(config, x) -> tuple[np.ndarray, float]:
    """The replan's initial state: the measured x projected onto the planner's state bounds, and how far it moved.
    The plan rides |phi| = phi_max for long arcs, so a measured phi is often a tracking error (~1e-6 rad) beyond
    the bound, and an initial state outside the path constraints makes the OCP infeasible."""
    x = np.asarray(x, dtype=float)
    xp = np.clip(x, config.state_lower, config.state_upper)
    return xp, float(np.max(np.abs(xp - x)))
