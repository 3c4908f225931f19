"""A campaign of an approach with its own guidance (campaign file `approach:` not chapter), flown on the core loop.

  PYTHONPATH=src/tsr_plant:src/tsr_planner:src/tsr_controller:src/tsr_msgs_py:src/tsr_sil \\
      .venv/bin/python bench/approach_campaign.py src/tsr_sil/config/truth_dispersions.yaml --out build/truth.jsonl \\
      [--runs N] [--workers 2] [--summary]

Each run: the campaign's draw (campaign_dispersions.sample_run) -> campaign_runs.run_spec (the RunSpec seam) ->
tsr_sil.fly. One JSON line per run, appended to --out; runs already there are skipped (resume). --summary prints
the capture rate (C within the tolerance at t_f and at t_f + 20 s) with its Wilson 95 % interval, for the runs
without a fault and, separately, those with one.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path


def fly_run(path: str, run_id: int) -> dict:
    import tsr_sil
    from tsr_sil.campaign_dispersions import sample_run
    from tsr_sil.campaign_runs import load_campaign, run_spec

    c = load_campaign(path)
    seed, values = sample_run(c, run_id)
    row = {"run_id": run_id, "seed": seed, "fault": values.get("fault_thruster", "none") != "none",
           "values": {k: v for k, v in values.items()}}
    c0, w0 = time.process_time(), time.perf_counter()
    try:
        s = tsr_sil.fly(run_spec(c, values, seed))
        cap, teth = s["capture"] or {}, s["tether"] or {}
        row.update(status=s["status"], reason=s["reason"], captured=s["captured"],
                   error_tf_m=cap.get("error_C_at_tf_m"), error_end_m=cap.get("error_C_end_m"),
                   max_error_hold_m=cap.get("max_error_C_hold_m"), fuel_to_tf_Ns=cap.get("fuel_to_tf_Ns"),
                   peak_T_C_N=teth.get("peak_substep_tension_C_N"), peak_T_P_N=teth.get("peak_substep_tension_P_N"),
                   max_bow_m=teth.get("max_bow_m"), dropped_commands=s["dropped_commands"])
    except Exception as exc:  # noqa: BLE001  (a run that raises is a row)
        row.update(status="failed", reason=f"{type(exc).__name__}: {exc}"[:300], captured=False)
    row.update(cpu_s=time.process_time() - c0, wall_s=time.perf_counter() - w0)
    return row


def summarize(rows: list[dict], tolerance_N: float = 2.0) -> dict:
    from tsr_sil.campaign_stats import wilson_interval

    out = {}
    for label, sel in (("no_fault", [r for r in rows if not r["fault"]]), ("fault", [r for r in rows if r["fault"]]),
                       ("all", rows)):
        n = len(sel)
        k = sum(bool(r["captured"]) for r in sel)
        k2 = sum(bool(r["captured"]) and max(r.get("peak_T_C_N") or math.inf, r.get("peak_T_P_N") or math.inf)
                 <= tolerance_N for r in sel)
        lo, hi = wilson_interval(k, n)
        lo2, hi2 = wilson_interval(k2, n)
        errs = sorted(r["error_tf_m"] for r in sel if r.get("error_tf_m") is not None)
        out[label] = {"runs": n, "captured": k, "rate": k / n if n else None, "wilson95": [lo, hi],
                      "captured_and_peak_le_2N": k2, "wilson95_peak": [lo2, hi2],
                      "error_tf_median_m": errs[len(errs) // 2] if errs else None,
                      "error_tf_max_m": errs[-1] if errs else None,
                      "failed_or_diverged": sum(r["status"] != "ok" for r in sel)}
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("file")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--runs", type=int, default=None, help="fly run ids 0..N-1 (default: the file's runs)")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--summary", action="store_true", help="only print the summary of --out")
    a = p.parse_args(argv)
    done = []
    if a.out.exists():
        done = [json.loads(line) for line in a.out.read_text().splitlines() if line.strip()]
    if not a.summary:
        from tsr_sil.campaign_runs import load_campaign
        c = load_campaign(a.file)
        n = c.runs if a.runs is None else a.runs
        todo = [i for i in range(n) if i not in {r["run_id"] for r in done}]
        a.out.parent.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        with ProcessPoolExecutor(a.workers) as pool, a.out.open("a") as f:
            for row in pool.map(fly_run, [a.file] * len(todo), todo):
                f.write(json.dumps(row) + "\n")
                f.flush()
                done.append(row)
                print(f"run {row['run_id']}: {row['status']} captured={row['captured']} "
                      f"err_tf={row.get('error_tf_m')} ({time.perf_counter() - t0:.0f} s)", file=sys.stderr,
                      flush=True)
    print(json.dumps(summarize(done)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
