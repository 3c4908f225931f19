"""Receding-horizon tether-aware guidance: replan the braking plan (guidance.plan) from the measured state.

Every replan_period_s of simulated time the reference is replanned from C's measured position and velocity
(ApproachInputs) and the measured tension at C, to the same capture point at the same t_f, warm-started from
the current plan (sampled on the new grid). The dynamics are time-invariant, so a replan at t0 is a plan
over the horizon t_f - t0, shifted by t0. Thrust bound: first the configured plan bound (0.15 N); only if
that is infeasible (the robot is behind) the plant's bound minus a fixed feedback margin (behind_thrust_max_N);
if that fails too, the current plan is kept and the failure counted. No replan once the horizon is below
min_horizon_s; after t_f the terminal capture phase of TetherAwareReference holds the capture point.
Deterministic: every solve is bounded by an iteration count, never by wall time.

  ctrl = receding.build(controller.default_config("tether-aware", 230.0), RecedingConfig(replan_period_s=20))
  u = ctrl.command(t_ns, inputs)   # as ApproachController; ctrl.reference.stats after the flight
"""
from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from tsr_plant import scenario

from . import controller as ctl
from .guidance import GuidanceError, TetherAwareReference, plan

APPROACH = "tether-aware-rh"  # the name under which the lead registers factory()


@dataclasses.dataclass(frozen=True)
class RecedingConfig:
    replan_period_s: float = 20.0  # simulated time between replans [s]; 0 = off (the plan-once approach)
    min_horizon_s: float = 60.0  # no replan when t_f - t is shorter [s] (20 s measured worse: docs/approach.md)
    behind_thrust_max_N: float = 0.18  # |F| bound when the configured one is infeasible: the plant's 0.2 N
    #                                    minus a fixed 0.02 N feedback margin (a disc: within 0.2 per body axis)
    min_intervals: int = 40  # replan grid: the plan's intervals scaled with the horizon, at least this many
    max_iter: int = 500  # IPOPT iterations per replan (a count, never a wall-clock limit)
    line_force_bias: bool = False  # offset-free: the replan carries the measured line force's deviation from the
    #                               modelled pull (-T r/|r|) as a constant force over the horizon
    line_force_tau_s: float = 5.0  # low-pass time constant of the measured line force for that bias [s]

    def __post_init__(self):
        checks = [("replan_period_s", self.replan_period_s, 0.0, 1e4), ("min_horizon_s", self.min_horizon_s, 0.0, 1e4),
                  ("behind_thrust_max_N", self.behind_thrust_max_N, 1e-6, 100.0),
                  ("min_intervals", self.min_intervals, 4, 10000), ("max_iter", self.max_iter, 1, 100000),
                  ("line_force_tau_s", self.line_force_tau_s, 1e-3, 1e3)]
        for name, v, lo, hi in checks:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not lo <= v <= hi:
                raise ctl.ApproachConfigError(f"{name}={v!r} must be a number in [{lo:g}, {hi:g}]")
        if 0 < self.replan_period_s < 0.1:
            raise ctl.ApproachConfigError(f"replan_period_s={self.replan_period_s} must be 0 (off) or >= 0.1 s")


class RecedingReference(TetherAwareReference):
    """TetherAwareReference whose plan is replaced by replan(t, inputs); plan times are absolute [s]."""

    def __init__(self, cfg: ctl.ApproachConfig, rh: RecedingConfig, r0, v0, r_f):
        super().__init__(cfg, r0, v0, r_f)
        self.rh = rh
        self._period_ns = int(round(rh.replan_period_s * 1e9))
        self._next_ns = self._period_ns
        self.bias = np.zeros(2)  # the current plan's constant force besides the modelled line pull [N]
        self.line_force_filtered = None  # low-pass of the measured line force at C (set by the controller)
        self.stats = {"replans": 0, "failed": 0, "behind": 0, "cpu_s": [], "iterations": [], "failures": []}

    def due(self, t_ns: int) -> bool:
        return (self._period_ns > 0 and t_ns >= self._next_ns
                and self.t_f - t_ns * 1e-9 >= self.rh.min_horizon_s)

    def _warm_start(self, t0: float, bound: float):
        def initial(tg):
            cols = [self._interp(t0 + float(t)) for t in tg]
            x = np.array([c[0] for c in cols]).T
            f = np.array([c[2] for c in cols]).T
            norm = np.maximum(np.linalg.norm(f, axis=0) / bound, 1.0)
            return x, f / norm, np.array([c[3] for c in cols])
        return initial

    def replan(self, t_ns: int, inp) -> bool:
        """Replan from the measured state at t_ns; True if the plan was replaced (else it is kept)."""
        while self._next_ns <= t_ns:
            self._next_ns += self._period_ns
        t0 = t_ns * 1e-9
        horizon = self.t_f - t0
        r = np.asarray(inp.r_C, float)
        v = np.asarray(inp.v_C, float)
        rv = float(r @ v)
        if rv < 0:  # the plan's passive reel (r . r' >= 0) holds at the start: drop a measured closing rate
            v = v - rv / float(r @ r) * r
        t_c, bias = None, np.zeros(2)
        if inp.line_force_C is not None:
            t_c = math.hypot(*inp.line_force_C)
            if self.rh.line_force_bias and self.line_force_filtered is not None:
                rn = float(np.linalg.norm(r))
                cap = self.g.tension_floor_N + (self.g.tension_brake_N - self.g.tension_floor_N) / (
                    1 + (rn / self.g.brake_length_m) ** 4)
                t0_plan = min(max(t_c, self.g.tension_floor_N), cap)
                bias = np.asarray(self.line_force_filtered) + t0_plan * r / rn
        n = max(self.rh.min_intervals, int(round(self.g.intervals * horizon / self.t_f)))
        c0 = time.process_time()
        sol, behind, reasons = None, False, []
        for bound in (self.g.thrust_max_N, self.rh.behind_thrust_max_N):
            g = dataclasses.replace(self.g, thrust_max_N=bound, intervals=n, max_iter=self.rh.max_iter)
            try:
                sol = plan(horizon, r, v, self.r_f, self.m, self.w, g, initial=self._warm_start(t0, bound),
                           tension_start_N=t_c, force_bias_N=bias)
                break
            except GuidanceError as exc:
                reasons.append(str(exc))
                behind = True
                if self.rh.behind_thrust_max_N <= self.g.thrust_max_N:
                    break
        self.stats["cpu_s"].append(time.process_time() - c0)
        self.stats["replans"] += 1
        if sol is None:
            self.stats["failed"] += 1
            self.stats["failures"].append((t0, reasons[-1]))
            return False
        self.stats["behind"] += behind
        self.stats["iterations"].append(sol["iterations"])
        self._t, self._x, self._xd = sol["t"] + t0, sol["x"], sol["xdot"]
        self._f, self._tc = sol["F"], sol["T"]
        self.solution = sol
        self.bias = bias
        return True

    def at(self, t: float):
        ref = super().at(t)
        if t >= self.t_f or not self.bias.any():
            return ref
        # the plan's thrust already works against the bias: the laws cancel only the rest of the line force
        return dataclasses.replace(ref, line_force=ref.line_force + self.bias)


class RecedingController(ctl.ApproachController):
    """ApproachController that lets its RecedingReference replan before the decision when one is due."""

    def command(self, t_ns: int, inp) -> np.ndarray:
        ref = self.reference
        usable = not inp.check()
        if usable and inp.line_force_C is not None:
            f = np.asarray(inp.line_force_C, float)
            if ref.line_force_filtered is None:
                ref.line_force_filtered = f
            else:
                k = min(1.0, self.cfg.control_period_s / ref.rh.line_force_tau_s)
                ref.line_force_filtered = ref.line_force_filtered + k * (f - ref.line_force_filtered)
        if usable and ref.due(t_ns):
            ref.replan(t_ns, inp)
        return super().command(t_ns, inp)


def build(cfg: ctl.ApproachConfig, rh: RecedingConfig = RecedingConfig(), r0=None, v0=None,
          r_f=scenario.CAPTURE_POINT_XZ_M) -> ctl.ApproachController:
    """The tether-aware controller with receding-horizon guidance (rh.replan_period_s = 0: plan once)."""
    if cfg.approach != "tether-aware":
        raise ctl.ApproachConfigError(f"receding horizon needs approach 'tether-aware', not {cfg.approach!r}")
    if rh.replan_period_s == 0:
        return ctl.build(cfg, r0, v0, r_f)
    if r0 is None or v0 is None:
        from .inputs import cartesian_from_polar
        r0, v0 = cartesian_from_polar(scenario.initial_state(deviation=False))
    return RecedingController(cfg, RecedingReference(cfg, rh, r0, v0, r_f))


def factory(t_f: float = 230.0, replan_period_s: float = RecedingConfig.replan_period_s, **changes):
    """Approach 'tether-aware-rh': the shipped tether-aware configuration with replanning every replan_period_s."""
    return build(ctl.default_config("tether-aware", t_f, **changes), RecedingConfig(replan_period_s=replan_period_s))
