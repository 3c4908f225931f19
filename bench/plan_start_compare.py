"""Paired summary of campaign rows (bench/approach_campaign.py outputs) flown with different approaches on the
same draws: captured (Wilson 95 %), captured with peak <= 2 N, peak max(T_C, T_P) median / p90 / max, fuel.

  python bench/plan_start_compare.py A.jsonl B.jsonl [--ids 0-59] [--markdown]

Only the run ids present in every file are compared.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))


def _peak(r):
    return max(r.get("peak_T_C_N") or math.inf, r.get("peak_T_P_N") or math.inf)


def _pct(values, q):
    v = sorted(values)
    if not v:
        return None
    i = min(len(v) - 1, max(0, int(math.ceil(q / 100 * len(v))) - 1))
    return v[i]


def stats(rows):
    from tsr_sil.campaign_stats import wilson_interval
    n = len(rows)
    k = sum(bool(r["captured"]) for r in rows)
    k2 = sum(bool(r["captured"]) and _peak(r) <= 2.0 for r in rows)
    peaks = [_peak(r) for r in rows]
    fuel = [r["fuel_to_tf_Ns"] for r in rows if r.get("fuel_to_tf_Ns") is not None]
    err = [r["error_tf_m"] for r in rows if r.get("error_tf_m") is not None]
    lo, hi = wilson_interval(k, n)
    return {"n": n, "captured": k, "wilson95": [round(lo, 3), round(hi, 3)], "captured_peak_le_2N": k2,
            "peak_le_2N": sum(p <= 2.0 for p in peaks), "peak_median_N": _pct(peaks, 50), "peak_p90_N": _pct(peaks, 90),
            "peak_max_N": max(peaks) if peaks else None, "fuel_median_Ns": _pct(fuel, 50),
            "fuel_max_Ns": max(fuel) if fuel else None, "err_tf_median_m": _pct(err, 50),
            "err_tf_max_m": max(err) if err else None}


def main(argv=None) -> int:
    from approach_campaign import parse_ids
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("files", nargs="+", type=Path)
    p.add_argument("--ids", default=None)
    p.add_argument("--markdown", action="store_true")
    a = p.parse_args(argv)
    sets = []
    for f in a.files:
        if not f.exists():
            print(f"plan_start_compare: {f}: no such file", file=sys.stderr)
            return 2
        sets.append({r["run_id"]: r for r in (json.loads(x) for x in f.read_text().splitlines() if x.strip())})
    ids = set.intersection(*(set(s) for s in sets))
    if a.ids:
        ids &= set(parse_ids(a.ids))
    ids = sorted(ids)
    out = []
    for f, s in zip(a.files, sets):
        rows = [s[i] for i in ids]
        for label, sel in (("no fault", [r for r in rows if not r["fault"]]), ("fault", [r for r in rows if r["fault"]]),
                           ("all", rows)):
            out.append({"file": f.name, "runs": label, **stats(sel)})
    if len(sets) == 2:
        a_, b_ = sets
        lower = sum(_peak(b_[i]) < _peak(a_[i]) for i in ids)
        out.append({"paired": f"{a.files[1].name} vs {a.files[0].name}", "ids": len(ids), "peak_lower_on": lower,
                    "err_tf_lower_on": sum((b_[i].get("error_tf_m") or math.inf) < (a_[i].get("error_tf_m") or math.inf)
                                           for i in ids)})
    if a.markdown:
        print("| rows | runs | n | captured (Wilson 95 %) | captured and peak ≤ 2 N | peak ≤ 2 N | peak median / p90 / max [N] "
              "| fuel to t_f median (max) [N s] | err t_f median (max) [m] |")
        print("|---|---|---|---|---|---|---|---|---|")
        for r in out:
            if "paired" in r:
                print(f"| paired | {r['paired']} | {r['ids']} | peak lower on {r['peak_lower_on']}, err t_f lower on "
                      f"{r['err_tf_lower_on']} | | | | | |")
                continue
            print(f"| {r['file']} | {r['runs']} | {r['n']} | {r['captured']} ({100 * r['wilson95'][0]:.1f}–"
                  f"{100 * r['wilson95'][1]:.1f} %) | {r['captured_peak_le_2N']} | {r['peak_le_2N']} | "
                  f"{r['peak_median_N']:.2f} / {r['peak_p90_N']:.2f} / {r['peak_max_N']:.2f} | "
                  f"{r['fuel_median_Ns']:.1f} ({r['fuel_max_Ns']:.1f}) | {r['err_tf_median_m']:.3f} ({r['err_tf_max_m']:.2f}) |")
    else:
        for r in out:
            print(json.dumps(r))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
