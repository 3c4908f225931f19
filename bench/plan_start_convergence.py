"""Convergence table of the plan start (docs/approach.md section 15): the tether-aware approach with the estimator
in the loop, on beads N = 10/20/40/80, from the chapter's deviations, typical navigation noise, seeds 0 and 1;
guidance from the nominal start (tether-aware) vs from the first measured sample (tether-aware-first-sample).

  PYTHONPATH=src/tsr_plant:src/tsr_planner:src/tsr_controller:src/tsr_msgs_py:src/tsr_sil \\
      .venv/bin/python bench/plan_start_convergence.py --out OUT.jsonl [--beads 10,20,40,80] [--seeds 0,1] \\
      [--approaches tether-aware,tether-aware-first-sample] [--workers 2]

One JSON line per flight, appended; flights already in --out are skipped (resume).
"""
from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path


def fly(approach: str, beads: int, seed: int) -> dict:
    from tsr_plant.navigation import TYPICAL_DEPLOYER_NOISE_STD, TYPICAL_NAV_NOISE_STD

    import tsr_sil
    from tsr_sil.spec import RunSpec

    spec = RunSpec(plant_model="beads", beads=beads, approach=approach, deviation=True,
                   sensors={"nav_noise_std": list(TYPICAL_NAV_NOISE_STD),
                            "deployer_noise_std": list(TYPICAL_DEPLOYER_NOISE_STD)}, sensor_seed=seed)
    c0 = time.process_time()
    s = tsr_sil.fly(spec)
    cap, teth = s["capture"] or {}, s["tether"] or {}
    return {"approach": approach, "beads": beads, "seed": seed, "status": s["status"], "captured": s["captured"],
            "error_tf_m": cap.get("error_C_at_tf_m"), "error_end_m": cap.get("error_C_end_m"),
            "max_error_hold_m": cap.get("max_error_C_hold_m"), "fuel_to_tf_Ns": cap.get("fuel_to_tf_Ns"),
            "peak_T_C_N": teth.get("peak_substep_tension_C_N"), "peak_T_P_N": teth.get("peak_substep_tension_P_N"),
            "max_bow_m": teth.get("max_bow_m"), "slack_percent": s.get("slack_percent"),
            "cpu_s": time.process_time() - c0}


def _ints(text: str, what: str) -> list[int]:
    try:
        return [int(v) for v in text.split(",")]
    except ValueError:
        raise SystemExit(f"plan_start_convergence: {what} must be comma-separated integers, not {text!r}") from None


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--beads", default="10,20,40,80")
    p.add_argument("--seeds", default="0,1")
    p.add_argument("--approaches", default="tether-aware,tether-aware-first-sample")
    p.add_argument("--workers", type=int, default=2)
    a = p.parse_args(argv)
    beads, seeds = _ints(a.beads, "--beads"), _ints(a.seeds, "--seeds")
    names = a.approaches.split(",")
    from tsr_sil import approaches
    bad = [n for n in names if n not in approaches.APPROACHES]
    if bad:
        print(f"plan_start_convergence: approach {bad[0]!r} is not registered", file=sys.stderr)
        return 2
    done = []
    if a.out.exists():
        done = [json.loads(line) for line in a.out.read_text().splitlines() if line.strip()]
    seen = {(r["approach"], r["beads"], r["seed"]) for r in done}
    todo = [c for c in itertools.product(names, beads, seeds) if c not in seen]
    todo.sort(key=lambda c: -c[1])  # the long flights first
    a.out.parent.mkdir(parents=True, exist_ok=True)
    with ProcessPoolExecutor(a.workers) as pool, a.out.open("a") as f:
        for row in pool.map(fly, *zip(*todo)) if todo else []:
            f.write(json.dumps(row) + "\n")
            f.flush()
            print(json.dumps(row), file=sys.stderr, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
