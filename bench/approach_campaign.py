"""A campaign of an approach with its own guidance (campaign file `approach:` not chapter), flown on the core loop.

  PYTHONPATH=src/tsr_plant:src/tsr_planner:src/tsr_controller:src/tsr_msgs_py:src/tsr_sil \\
      .venv/bin/python bench/approach_campaign.py src/tsr_sil/config/truth_dispersions.yaml --out build/truth.jsonl \\
      [--runs N | --ids 0-59,70] [--approach NAME] [--workers 2] [--summary]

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


def parse_ids(text: str) -> list[int]:
    """Run ids from '0-59,70,80-82' (ranges inclusive)."""
    ids = []
    for part in text.split(","):
        lo, _, hi = part.strip().partition("-")
        try:
            a, b = int(lo), int(hi) if hi else int(lo)
        except ValueError:
            raise ValueError(f"--ids: {part!r} is not an id or a range a-b") from None
        if a < 0 or b < a:
            raise ValueError(f"--ids: {part!r} must be a non-negative id or a range a-b with a <= b")
        ids.extend(range(a, b + 1))
    return sorted(set(ids))


def fly_run(path: str, run_id: int, approach: str | None = None) -> dict:
    import tsr_sil
    from tsr_sil.campaign_dispersions import sample_run
    from tsr_sil.campaign_runs import load_campaign, run_spec

    c = load_campaign(path)
    seed, values = sample_run(c, run_id)
    row = {"run_id": run_id, "seed": seed, "fault": values.get("fault_thruster", "none") != "none",
           "values": {k: v for k, v in values.items()}}
    if approach is not None:
        row["approach"] = approach
    c0, w0 = time.process_time(), time.perf_counter()
    try:
        spec = run_spec(c, values, seed)
        if approach is not None:  # the same draw flown with another approach (paired comparison)
            import dataclasses
            spec = dataclasses.replace(spec, approach=approach)
        s = tsr_sil.fly(spec)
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
    p.add_argument("--ids", default=None, help="fly these run ids, e.g. 0-59 or 0-9,40 (instead of --runs)")
    p.add_argument("--approach", default=None, help="fly the draws with this registered approach instead of the "
                   "file's (e.g. tether-aware-first-sample)")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--summary", action="store_true", help="only print the summary of --out")
    a = p.parse_args(argv)
    done = []
    if a.out.exists():
        done = [json.loads(line) for line in a.out.read_text().splitlines() if line.strip()]
    if not a.summary:
        from tsr_sil.campaign_runs import load_campaign
        c = load_campaign(a.file)
        if a.ids is not None:
            try:
                ids = parse_ids(a.ids)
            except ValueError as exc:
                print(f"approach_campaign: {exc}", file=sys.stderr)
                return 2
        else:
            ids = list(range(c.runs if a.runs is None else a.runs))
        if a.approach is not None:
            from tsr_sil import approaches
            if a.approach not in approaches.APPROACHES:
                print(f"approach_campaign: approach {a.approach!r} is not registered "
                      f"(known: {sorted(approaches.APPROACHES)})", file=sys.stderr)
                return 2
        todo = [i for i in ids if i not in {r["run_id"] for r in done}]
        a.out.parent.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        with ProcessPoolExecutor(a.workers) as pool, a.out.open("a") as f:
            for row in pool.map(fly_run, [a.file] * len(todo), todo, [a.approach] * len(todo)):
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
