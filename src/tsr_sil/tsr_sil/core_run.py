"""`tsr_sil.fly(spec)`: a RunSpec flown by the core loop (no ROS): plan (cached) or load the saved plan, close the
loop in lockstep (tsr_sil.core_loop.fly), summarize with the one builder (tsr_sil.summary). For the same spec
the final state, fuel and every metric equal `tsr_sil.run(spec)`'s (tests/test_run_spec.py)."""
from __future__ import annotations

from pathlib import Path

from . import approaches, core_loop
from .spec import RunSpec
from .summary import RunSummary


def trajectory_of(spec: RunSpec, cache_dir: Path | None | bool = True):
    """The trajectory the run tracks, in its wire form: the saved plan, or the (cached) plan of spec.plan_spec()."""
    if spec.plan_file is not None:
        from tsr_msgs_py.views import Trajectory
        return core_loop.wire_trajectory(Trajectory.load(spec.plan_file))
    return core_loop.plan(spec.plan_spec(), cache_dir)


def fly(spec: RunSpec, trajectory=None, *, cache_dir: Path | None | bool = True, observer=None) -> RunSummary:
    """One run of `spec` on the core loop; `trajectory` (wire form) skips planning. With replanning the planner
    is called synchronously at each due replan (core_loop.Replanner). `observer(plant)`: see core_loop.fly."""
    if not isinstance(spec, RunSpec):
        raise TypeError(f"fly needs a RunSpec, got {type(spec).__name__}")
    replanner = None
    if spec.replanning.on:
        from tsr_planner.receding import ReplanConfig
        r = spec.replanning
        replanner = core_loop.Replanner(spec.plan_spec(), ReplanConfig(r.period_s, r.latency_s, r.min_horizon_s))
        trajectory = replanner.trajectory
    elif trajectory is None and approaches.uses_plan(spec.approach):
        trajectory = trajectory_of(spec, cache_dir)
    res = core_loop.fly(spec.loop_config(), trajectory, record_y=False, replanner=replanner, observer=observer)
    out = core_loop.summarize(res, trajectory, spec=spec)
    if replanner is not None:
        ok = [e for e in replanner.log if e["ok"]]
        times = [float(e["solve_time_s"]) for e in replanner.log]
        out.update(replan_count=len(ok), replan_failures=len(replanner.log) - len(ok), late_replans=0,
                   replan_solve_time_s={"max": max(times) if times else None,
                                        "mean": sum(times) / len(times) if times else None},
                   replanning={"period_s": spec.replanning.period_s, "latency_s": spec.replanning.latency_s,
                               "min_horizon_s": spec.replanning.min_horizon_s, "log": list(replanner.log)})
    return out
