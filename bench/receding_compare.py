"""Paired comparison of flights from bench/approach_study.py outputs (docs/approach.md, receding horizon).

  python bench/receding_compare.py PLAN_ONCE.jsonl RH.jsonl [RH2.jsonl ...]
Pairs the RH flights with the plan-once flight of the same draw index (or the same line order when the
inputs carry no 'draw'); prints one JSON line: runs, captured each, Wilson 95 % intervals, paired
differences of the error at t_f, peaks, fuel, replan counts and CPU."""
import json
import statistics
import sys

from tsr_sil.campaign_stats import wilson_interval


def load(path):
    rows = [json.loads(line) for line in open(path) if line.strip()]
    return {r.get("draw", i): r for i, r in enumerate(rows)}


def summary(once: dict, rh: dict) -> dict:
    keys = sorted(k for k in rh if k in once)
    a, b = [once[k] for k in keys], [rh[k] for k in keys]
    n = len(keys)
    cap = lambda rows: sum(bool(r["captured"]) for r in rows)  # noqa: E731
    cap2 = lambda rows: sum(bool(r["captured"]) and max(r["peak_tension_C_N"], r["peak_tension_P_N"]) <= 2.0  # noqa: E731
                            for r in rows)
    d_err = [y["error_tf_m"] - x["error_tf_m"] for x, y in zip(a, b)]
    out = {"runs": n, "draws": keys}
    for name, rows in (("plan_once", a), ("receding", b)):
        c = cap(rows)
        out[name] = {"captured": c, "wilson95": [round(v, 3) for v in wilson_interval(c, n)] if n else None,
                     "captured_within_2N": cap2(rows),
                     "error_tf_median_m": round(statistics.median(r["error_tf_m"] for r in rows), 4),
                     "error_tf_max_m": round(max(r["error_tf_m"] for r in rows), 4),
                     "error_tf20_max_m": round(max(r["error_tf20_m"] for r in rows), 4),
                     "fuel_median_Ns": round(statistics.median(r["fuel_tf_Ns"] for r in rows), 2),
                     "peak_C_max_N": round(max(r["peak_tension_C_N"] for r in rows), 3),
                     "peak_P_max_N": round(max(r["peak_tension_P_N"] for r in rows), 3)}
    out["error_tf_rh_minus_once_m"] = {"median": round(statistics.median(d_err), 4), "min": round(min(d_err), 4),
                                       "max": round(max(d_err), 4), "rh_better": sum(d < 0 for d in d_err)}
    if b and "replans" in b[0]:
        out["replans_per_flight"] = statistics.median(r["replans"] for r in b)
        out["replans_failed"] = sum(r["replans_failed"] for r in b)
        out["replans_behind"] = sum(r["replans_behind"] for r in b)
        out["replan_cpu_s_median_of_medians"] = round(statistics.median(r["replan_cpu_s_median"] for r in b), 3)
        out["replan_cpu_s_max"] = round(max(r["replan_cpu_s_max"] for r in b), 3)
    return out


if __name__ == "__main__":
    if len(sys.argv) < 3:
        print("usage: receding_compare.py PLAN_ONCE.jsonl RH.jsonl [RH2.jsonl ...]", file=sys.stderr)
        raise SystemExit(2)
    rh = {}
    for p in sys.argv[2:]:
        rh.update(load(p))
    print(json.dumps(summary(load(sys.argv[1]), rh)))
