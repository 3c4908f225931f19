"""Planner benchmark: one JSON line per (model, case).

Cases, chapter scenario (tf 230 s, default PlannerConfig):
  cold_first   the first plan in the process: includes building every NLP of the refinement sequence
  cold         plan from the kinematic initial guess, refinement included, NLPs already built (what a
               long-running planner node sees): median over --runs
  warm_replan  replan from the plan's state at t = 20 s perturbed by 0.1 m in l and 0.01 deg in theta
               (a tracking error), primal-dual warm start on the cut mesh: median over --runs
  warm_replan_large  same with 0.5 m, 0.01 m/s and 0.2 deg (may need a refinement step)
Targets (2-core machine): cold <= 1.0 s, warm replan <= 0.2 s.

    python bench/bench_planner.py [--runs 5] [--models coupled,chapter,rod]
"""
from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
for pkg in ("tsr_msgs_py", "tsr_plant", "tsr_planner"):  # run from a source checkout too
    path = os.path.join(HERE, "..", "src", pkg)
    if os.path.isdir(path) and path not in sys.path:
        sys.path.insert(0, path)

import numpy as np  # noqa: E402

from tsr_planner import ocp  # noqa: E402

TARGETS_S = {"cold": 1.0, "warm_replan": 0.2}


def _timed(fn):
    t0 = time.perf_counter()
    res = fn()
    return time.perf_counter() - t0, res


def _line(model, case, times, res, **extra):
    out = {"bench": "planner", "model": model, "case": case, "runs": len(times),
           "median_s": round(statistics.median(times), 4), "min_s": round(min(times), 4),
           "max_s": round(max(times), 4), "status": res.status, "iterations": res.iterations,
           "mesh_solves": len(res.mesh_history), "mesh_nodes": res.mesh.n_collocation + 1 if res.mesh else 0,
           "mesh_intervals": res.mesh.n_intervals if res.mesh else 0,
           "error_estimate": res.error_estimate, "cost": res.cost, "tf": res.tf}
    if case in TARGETS_S:
        out["target_s"] = TARGETS_S[case]
        out["meets_target"] = out["median_s"] <= TARGETS_S[case]
    out.update(extra)
    print(json.dumps({k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in out.items()}),
          flush=True)


def bench_model(model: str, runs: int) -> None:
    cfg = ocp.PlannerConfig(model=model)
    ocp.SOLVER_CACHE.clear()
    t, cold = _timed(lambda: ocp.Planner(cfg).plan())
    _line(model, "cold_first", [t], cold)
    times = []
    for _ in range(runs):
        t, cold = _timed(lambda: ocp.Planner(cfg).plan())
        times.append(t)
    _line(model, "cold", times, cold)
    if not cold.ok:
        return
    x20 = cold.solution.evaluate([20.0])[0][0]
    for case, dx in (("warm_replan", [0.1, 0.0, math.radians(0.01), 0, 0, 0]),
                     ("warm_replan_large", [0.5, 0.01, math.radians(0.2), 0, 0, 0])):
        x_new = x20 + np.array(dx)
        t_first, res = _timed(lambda: ocp.Planner(cfg).replan(x_new, 20.0, cold))
        times = []
        for _ in range(runs):
            t, res = _timed(lambda: ocp.Planner(cfg).replan(x_new, 20.0, cold))
            times.append(t)
        _line(model, case, times, res, first_s=round(t_first, 4), perturbation=dx)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--models", default="coupled,chapter,rod")
    args = ap.parse_args(argv)
    for model in args.models.split(","):
        bench_model(model.strip(), max(1, args.runs))
    bench_tension_floor(max(1, args.runs))
    return 0


def bench_tension_floor(runs: int, floor_n: float = 0.01) -> None:
    """Cold solve of the coupled plan with the tether tension floor (NLPs already built)."""
    cfg = ocp.PlannerConfig(model="coupled", min_tether_tension_N=floor_n)
    ocp.Planner(cfg).plan()
    times = []
    for _ in range(runs):
        t, res = _timed(lambda: ocp.Planner(cfg).plan())
        times.append(t)
    _line("coupled", "cold_tension_floor", times, res, min_tether_tension_N=floor_n)


if __name__ == "__main__":
    sys.exit(main())
