"""Planner benchmark: one JSON line per (model, settings, case). `make bench` runs it.

Chapter scenario, tf 230 s. settings "fast" = PlannerConfig() (mesh reuse, refinement bound push 1e-4), "reference"
= PlannerConfig.reference() (the behaviour before the speed options). Cases:
  first_in_process  the first plan of a fresh Python process (NLP construction included; imports excluded):
                    one subprocess per run
  cold              plan from the kinematic guess, NLPs already built (a long-running planner node)
  warm_replan       replan from the plan's state at t = 20 s perturbed by 0.1 m in l and 0.01 deg in theta
  warm_replan_large same with 0.5 m, 0.01 m/s and 0.2 deg
  cold_paired       cold plans with fast and reference settings alternating: per-pair time ratios
Each line: wall time median / min / max over --runs, CPU time (process) median, IPOPT iterations, mesh solves and
nodes, J (cost), and for cold plans the open-loop accuracy (accuracy.resimulate: 0.1 s hold, C miss, phi excess).
Wall times on the shared 2-core machine vary by 2x and more with the other jobs: compare ratios within one run.
Targets: cold <= 0.2 s, warm replan <= 0.05 s, first in process <= 0.5 s.

    python bench/bench_planner.py [--runs 5] [--models coupled,chapter,rod] [--settings fast,reference]
"""
from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
for pkg in ("tsr_msgs_py", "tsr_plant", "tsr_planner"):  # run from a source checkout too
    path = os.path.join(HERE, "..", "src", pkg)
    if os.path.isdir(path) and path not in sys.path:
        sys.path.insert(0, path)

import numpy as np  # noqa: E402

from tsr_planner import accuracy, ocp  # noqa: E402

TARGETS_S = {"cold": 0.2, "warm_replan": 0.05, "first_in_process": 0.5}

_FIRST = """
import json, sys, time
sys.path[:0] = {paths!r}
from tsr_planner import ocp
cfg = ocp.PlannerConfig.reference(model={model!r}) if {reference!r} else ocp.PlannerConfig(model={model!r})
w, c = time.perf_counter(), time.process_time()
res = ocp.Planner(cfg).plan()
print(json.dumps({{"wall": time.perf_counter() - w, "cpu": time.process_time() - c, "it": res.iterations,
                  "nodes": res.mesh.n_collocation + 1, "solves": len(res.mesh_history), "cost": res.cost}}))
"""


def _config(model, settings):
    return ocp.PlannerConfig.reference(model=model) if settings == "reference" else ocp.PlannerConfig(model=model)


def _timed(fn):
    w, c = time.perf_counter(), time.process_time()
    res = fn()
    return time.perf_counter() - w, time.process_time() - c, res


def _emit(out):
    print(json.dumps({k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in out.items()}),
          flush=True)


def _line(model, settings, case, walls, cpus, res, **extra):
    out = {"bench": "planner", "model": model, "settings": settings, "case": case, "runs": len(walls),
           "median_s": round(statistics.median(walls), 4), "min_s": round(min(walls), 4),
           "max_s": round(max(walls), 4), "cpu_median_s": round(statistics.median(cpus), 4), "status": res.status,
           "iterations": res.iterations, "mesh_solves": len(res.mesh_history),
           "mesh_nodes": res.mesh.n_collocation + 1 if res.mesh else 0,
           "nodes_per_solve": [h["nodes"] for h in res.mesh_history], "cost": res.cost, "tf": res.tf}
    if case in TARGETS_S:
        out["target_s"] = TARGETS_S[case]
        out["meets_target"] = out["median_s"] <= TARGETS_S[case]
    out.update(extra)
    _emit(out)


def bench_first_in_process(model, settings, runs):
    paths = [p for p in sys.path if "src" in p]
    code = _FIRST.format(paths=paths, model=model, reference=settings == "reference")
    rows = []
    for _ in range(runs):
        proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
        rows.append(json.loads(proc.stdout.strip().splitlines()[-1]))
    walls, cpus = [r["wall"] for r in rows], [r["cpu"] for r in rows]
    out = {"bench": "planner", "model": model, "settings": settings, "case": "first_in_process", "runs": runs,
           "median_s": round(statistics.median(walls), 4), "min_s": round(min(walls), 4),
           "max_s": round(max(walls), 4), "cpu_median_s": round(statistics.median(cpus), 4),
           "iterations": rows[-1]["it"], "mesh_solves": rows[-1]["solves"], "mesh_nodes": rows[-1]["nodes"],
           "cost": rows[-1]["cost"], "target_s": TARGETS_S["first_in_process"]}
    out["meets_target"] = out["median_s"] <= out["target_s"]
    _emit(out)


def bench_model(model: str, settings: str, runs: int) -> None:
    cfg = _config(model, settings)
    bench_first_in_process(model, settings, runs)
    ocp.Planner(cfg).plan()  # builds the NLPs (and remembers the mesh)
    walls, cpus = [], []
    for _ in range(runs):
        w, c, cold = _timed(lambda: ocp.Planner(cfg).plan())
        walls.append(w)
        cpus.append(c)
    fig = accuracy.resimulate(cold.solution, cfg) if cold.ok else {}
    _line(model, settings, "cold", walls, cpus, cold, c_miss_m=fig.get("c_miss_m"),
          phi_excess_deg=fig.get("phi_excess_deg"))
    if not cold.ok:
        return
    x20 = cold.solution.evaluate([20.0])[0][0]
    for case, dx in (("warm_replan", [0.1, 0.0, math.radians(0.01), 0, 0, 0]),
                     ("warm_replan_large", [0.5, 0.01, math.radians(0.2), 0, 0, 0])):
        x_new = x20 + np.array(dx)
        w_first, _, res = _timed(lambda: ocp.Planner(cfg).replan(x_new, 20.0, cold))
        walls, cpus = [], []
        for _ in range(runs):
            w, c, res = _timed(lambda: ocp.Planner(cfg).replan(x_new, 20.0, cold))
            walls.append(w)
            cpus.append(c)
        _line(model, settings, case, walls, cpus, res, first_s=round(w_first, 4), perturbation=dx)


def bench_paired(model: str, runs: int) -> None:
    """Cold plans, fast and reference settings alternating (both NLP sets built), so that the load of other jobs
    hits both alike: per-pair time ratios fast / reference."""
    cfgs = {"fast": _config(model, "fast"), "reference": _config(model, "reference")}
    for cfg in cfgs.values():
        ocp.Planner(cfg).plan()
    walls, cpus = {"fast": [], "reference": []}, {"fast": [], "reference": []}
    for _ in range(runs):
        for name, cfg in cfgs.items():
            w, c, _ = _timed(lambda: ocp.Planner(cfg).plan())
            walls[name].append(w)
            cpus[name].append(c)
    ratio_w = [f / r for f, r in zip(walls["fast"], walls["reference"])]
    ratio_c = [f / r for f, r in zip(cpus["fast"], cpus["reference"])]
    _emit({"bench": "planner", "model": model, "case": "cold_paired", "runs": runs,
           "fast_median_s": round(statistics.median(walls["fast"]), 4),
           "fast_min_max_s": [round(min(walls["fast"]), 4), round(max(walls["fast"]), 4)],
           "reference_median_s": round(statistics.median(walls["reference"]), 4),
           "reference_min_max_s": [round(min(walls["reference"]), 4), round(max(walls["reference"]), 4)],
           "ratio_wall_median": round(statistics.median(ratio_w), 3),
           "ratio_wall_min_max": [round(min(ratio_w), 3), round(max(ratio_w), 3)],
           "ratio_cpu_median": round(statistics.median(ratio_c), 3),
           "ratio_cpu_min_max": [round(min(ratio_c), 3), round(max(ratio_c), 3)]})


def bench_tension_floor(runs: int, floor_n: float = 0.01) -> None:
    """Cold solve of the coupled plan with the tether tension floor (NLPs already built)."""
    cfg = ocp.PlannerConfig(model="coupled", min_tether_tension_N=floor_n)
    ocp.Planner(cfg).plan()
    walls, cpus = [], []
    for _ in range(runs):
        w, c, res = _timed(lambda: ocp.Planner(cfg).plan())
        walls.append(w)
        cpus.append(c)
    _line("coupled", "fast", "cold_tension_floor", walls, cpus, res, min_tether_tension_N=floor_n)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--models", default="coupled,chapter,rod")
    ap.add_argument("--settings", default="fast,reference")
    ap.add_argument("--no-tension", action="store_true", help="skip the tension-floor case")
    args = ap.parse_args(argv)
    for settings in args.settings.split(","):
        for model in args.models.split(","):
            bench_model(model.strip(), settings.strip(), max(1, args.runs))
    for model in args.models.split(","):
        bench_paired(model.strip(), max(1, args.runs))
    if not args.no_tension:
        bench_tension_floor(max(1, args.runs))
    return 0


if __name__ == "__main__":
    sys.exit(main())
