"""ZOH planner benchmark against the issue's accuracy and speed targets: one JSON line per case. `make bench` runs it.

PlannerConfig(transcription="zoh"), chapter scenario, coupled model. Cases (NLPs of the same period count built
once before timing, except first_in_process; no plan or mesh is stored between the timed runs):
  first_in_process    the first plan of a fresh Python process (NLP construction included, imports excluded; the
                      compiled stage derivatives of codegen.py are loaded from disk, built once per machine)
  cold                from the kinematic guess: the chapter problem, and (energy) with tf = 250 s,
                      mu = 0.0054 kg/m, m_B = 2.1 kg, the chapter's deviated initial state
  warm_replan         replan from the plan's state at t = 20 s perturbed by 0.1 m in l and 0.01 deg in theta
  lgr_cold            the LGR planner's cold plan (PlannerConfig(): mesh memory on; its first plan in this
                      process may use the shipped mesh) in the same run, for the ratio
Each line: wall and CPU time (median, min, max over --runs), IPOPT iterations, J, fuel, and the accuracy flown
as the controller flies it on the plan's own model (accuracy.resimulate: 0.1 s hold, RK4 8 substeps): C miss,
phi excess, J relative to the LGR reference (3.3920514890069504, the chapter problem only). Wall times on the shared
2-core machine vary by 2x and more with the other jobs: compare CPU times and ratios within one run.

    python bench/bench_planner_zoh.py [--runs 2] [--costs energy,fuel]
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

from tsr_plant import scenario  # noqa: E402
from tsr_planner import accuracy, ocp  # noqa: E402

LGR_REFERENCE_J = 3.3920514890069504
TARGETS = {"energy": {"cold_s": 0.2, "warm_replan_s": 0.05, "first_in_process_s": 0.5},
           "fuel": {"cold_s": 5.0, "warm_replan_s": 0.5}}
ACCURACY_TARGETS = {"c_miss_m": 0.01, "phi_excess_deg": 0.01, "j_rel": 1e-4}

_FIRST = """
import json, sys, time
sys.path[:0] = {paths!r}
from tsr_planner import ocp
cfg = ocp.PlannerConfig(transcription="zoh", cost={cost!r})
w, c = time.perf_counter(), time.process_time()
res = ocp.Planner(cfg).plan()
print(json.dumps({{"wall": time.perf_counter() - w, "cpu": time.process_time() - c, "it": res.iterations,
                  "cost": res.cost, "ok": res.ok}}))
"""
VARIANTS = {"chapter": {}, "tf_250": {"tf_s": 250.0}, "mu_0.0054": {"mu": 0.0054}, "m_B_2.1": {"m_B": 2.1},
            "x0_deviated": {"x0": tuple(scenario.initial_state(deviation=True))}}


def _config(cost, variant):
    changes = dict(VARIANTS[variant])
    params = {k: changes.pop(k) for k in ("mu", "m_B") if k in changes}
    cfg = ocp.PlannerConfig(transcription="zoh", cost=cost, **changes)
    return cfg.replace(params=cfg.params.replace(**params)) if params else cfg


def _timed(fn):
    w, c = time.perf_counter(), time.process_time()
    res = fn()
    return time.perf_counter() - w, time.process_time() - c, res


def _stats(values):
    return {"median": round(statistics.median(values), 4), "min": round(min(values), 4), "max": round(max(values), 4)}


def _emit(out):
    print(json.dumps({k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in out.items()}),
          flush=True)


def _accuracy(res, chapter_problem: bool) -> dict:
    if not res.ok:
        return {"ok": False, "reason": res.reason}
    fig = accuracy.resimulate(res.solution, res.config)
    out = {"ok": True, "c_miss_m": fig["c_miss_m"], "phi_excess_deg": fig["phi_excess_deg"], "J": res.energy_N2s,
           "fuel_Ns": res.fuel_Ns, "iterations": res.iterations}
    if chapter_problem:
        out["J_rel_lgr_reference"] = (res.energy_N2s - LGR_REFERENCE_J) / LGR_REFERENCE_J
    return out


def bench_first(cost, runs):
    paths = [os.path.join(HERE, "..", "src", p) for p in ("tsr_msgs_py", "tsr_plant", "tsr_planner")]
    walls, cpus = [], []
    for _ in range(runs):
        out = subprocess.run([sys.executable, "-c", _FIRST.format(paths=paths, cost=cost)], capture_output=True,
                             text=True, check=True).stdout.strip().splitlines()[-1]
        d = json.loads(out)
        walls.append(d["wall"])
        cpus.append(d["cpu"])
    _emit({"bench": "planner_zoh", "cost": cost, "case": "first_in_process", "wall_s": _stats(walls),
           "cpu_s": _stats(cpus), "iterations": d["it"], "target_s": TARGETS[cost].get("first_in_process_s")})


def bench_cold_and_warm(cost, runs):
    for variant in VARIANTS if cost == "energy" else ["chapter"]:  # (a fuel plan costs ~10x an energy plan)
        cfg = _config(cost, variant)
        planner = ocp.Planner(cfg)
        planner.plan()  # builds the NLP of this period count (and compiles the stage functions once)
        walls, cpus = [], []
        for _ in range(runs):
            w, c, res = _timed(planner.plan)
            walls.append(w)
            cpus.append(c)
        _emit({"bench": "planner_zoh", "cost": cost, "case": "cold", "problem": variant, "wall_s": _stats(walls),
               "cpu_s": _stats(cpus), "target_s": TARGETS[cost]["cold_s"], **_accuracy(res, variant == "chapter")})
        if variant != "chapter":
            continue
        x20 = res.solution.evaluate([20.0])[0][0] + np.array([0.1, 0, math.radians(0.01), 0, 0, 0])
        planner.replan(x20, 20.0, res)  # builds the NLP of the shorter horizon
        walls, cpus = [], []
        for _ in range(runs):
            w, c, warm = _timed(lambda: planner.replan(x20, 20.0, res))
            walls.append(w)
            cpus.append(c)
        _emit({"bench": "planner_zoh", "cost": cost, "case": "warm_replan", "wall_s": _stats(walls),
               "cpu_s": _stats(cpus), "target_s": TARGETS[cost]["warm_replan_s"], **_accuracy(warm, False)})


def bench_lgr(runs):
    """The LGR planner cold: the chapter problem (its mesh remembered or shipped) and tf = 250 s with nothing
    remembered (MESH_MEMORY cleared before each run: the full refinement path)."""
    for problem, cfg in (("chapter", ocp.PlannerConfig()), ("tf_250_unstored", ocp.PlannerConfig(tf_s=250.0))):
        planner = ocp.Planner(cfg)
        planner.plan()
        walls, cpus = [], []
        for _ in range(runs):
            if problem != "chapter":
                ocp.MESH_MEMORY.clear()
            w, c, res = _timed(planner.plan)
            walls.append(w)
            cpus.append(c)
        _emit({"bench": "planner_zoh", "cost": "energy", "case": "lgr_cold", "problem": problem,
               "wall_s": _stats(walls), "cpu_s": _stats(cpus), **_accuracy(res, problem == "chapter")})


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=2)
    ap.add_argument("--costs", default="energy,fuel")
    args = ap.parse_args(argv)
    costs = [c for c in args.costs.split(",") if c]
    bad = [c for c in costs if c not in TARGETS]
    if bad or args.runs < 1:
        print(f"bench_planner_zoh: bad --costs {bad} or --runs {args.runs}", file=sys.stderr)
        return 2
    bench_lgr(args.runs)
    for cost in costs:
        bench_first(cost, args.runs)
        bench_cold_and_warm(cost, args.runs)
    return 0


if __name__ == "__main__":
    sys.exit(main())
