"""Statistics of a campaign report beyond the capture rate: distribution-free percentile intervals, failure
categories by rule, where a dispersion applies (conditional analyses), the estimate against the number of runs,
and the capture envelope of a sweep.
"""
from __future__ import annotations

import math

import numpy as np

# quantities that only mean something when a fault is present: analysed over the faulted runs only
FAULT_QUANTITIES = ("fault_mode", "fault_value", "fault_start_s", "fault_duration_s")
OUT_OF_FAMILY_SIGMAS = 3.0
Z95 = 1.959963984540054


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion."""
    if n <= 0:
        return (math.nan, math.nan)
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    lo, hi = centre - half, centre + half
    # the ends are exactly 0 / 1 when every run failed / succeeded (the formula gives them up to rounding)
    return (0.0 if successes == 0 else max(0.0, lo), 1.0 if successes == n else min(1.0, hi))


def percentile_intervals(values, qs=(50, 95, 99), confidence: float = 0.95) -> dict:
    """Distribution-free confidence interval of each percentile from the order statistics: the ranks l < u with
    P(X_(l) <= q_p <= X_(u)) >= confidence under Binomial(n, p) (no bootstrap: exact for continuous data).
    [nan, nan] where n is too small for the interval to exist."""
    from scipy.stats import binom

    v = np.sort(np.asarray(values, dtype=float))
    v = v[np.isfinite(v)]
    n = v.size
    out = {}
    a = (1 - confidence) / 2
    for q in qs:
        p = q / 100.0
        if n == 0:
            out[f"P{q}"] = [math.nan, math.nan]
            continue
        lo_rank = int(binom.ppf(a, n, p))  # X_(lo_rank) with 1-based ranks; 0 means below the sample
        hi_rank = int(binom.ppf(1 - a, n, p)) + 1
        out[f"P{q}"] = [float(v[lo_rank - 1]) if lo_rank >= 1 else math.nan,
                        float(v[hi_rank - 1]) if hi_rank <= n else math.nan]
    return out


def fault_present(cols: dict, n: int) -> np.ndarray:
    thr = cols.get("d_fault_thruster")
    mode = cols.get("d_fault_mode")
    if thr is None:
        return np.zeros(n, dtype=bool)
    present = np.array([t not in (None, "none") for t in thr])
    if mode is not None:
        present &= np.array([m not in (None, "none") for m in mode])
    return present


def applies(name: str, cols: dict, n: int) -> np.ndarray:
    """Runs where the dispersed quantity `name` acts (the fault's value, timing, mode: only with a fault)."""
    if name in FAULT_QUANTITIES:
        return fault_present(cols, n)
    return np.ones(n, dtype=bool)


def out_of_family(cols: dict, n: int, dispersions: dict) -> list[list[str]]:
    """Per run, the normal draws beyond OUT_OF_FAMILY_SIGMAS standard deviations from their mean."""
    flags: list[list[str]] = [[] for _ in range(n)]
    for name, spec in dispersions.items():
        if not isinstance(spec, dict) or spec.get("dist") not in ("normal", "truncnormal"):
            continue
        vals = cols.get(f"d_{name}")
        mean, std = spec.get("a"), spec.get("b")
        if vals is None or not isinstance(std, (int, float)) or std <= 0:
            continue
        for i, v in enumerate(vals):
            if isinstance(v, (int, float)) and abs(v - mean) > OUT_OF_FAMILY_SIGMAS * std:
                flags[i].append(name)
    return flags


def failure_categories(cols: dict, captured: np.ndarray, dispersions: dict) -> list[dict]:
    """Every run that was not captured, in the first category whose rule it meets, with how often the rule's
    condition misses over all runs that meet it (e.g. 8 of the 13 runs whose fault lasts to the end miss)."""
    n = captured.size
    status = np.array(cols["status"], dtype=object)
    present = fault_present(cols, n)
    end = np.array(cols.get("sim_time_s", [math.nan] * n), dtype=float)
    start = np.array([v if isinstance(v, (int, float)) else math.nan for v in cols.get("d_fault_start_s", [math.nan] * n)],
                     dtype=float)
    dur = np.array([v if isinstance(v, (int, float)) else math.nan
                    for v in cols.get("d_fault_duration_s", [math.inf] * n)], dtype=float)
    to_end = present & ~(start + dur < end)  # a fault window not closed before the run ended (nan: open)
    ooff = out_of_family(cols, n, dispersions)
    rules = [
        ("run error", "the run raised (status failed)", status == "failed"),
        ("diverged", "the integrator or the state went invalid", status == "diverged"),
        ("fault to the end", "a thruster fault whose window lasts to the end of the run", to_end),
        ("fault, recovered window", "a thruster fault that ended before the end of the run", present & ~to_end),
        ("out of family", f"a normal draw beyond {OUT_OF_FAMILY_SIGMAS:g} std of its mean",
         np.array([bool(f) for f in ooff])),
        ("no rule", "none of the rules above: within the dispersions", np.ones(n, dtype=bool)),
    ]
    left = ~captured
    ids = np.array(cols["run_id"])
    out = []
    for name, rule, cond in rules:
        cond = np.asarray(cond, dtype=bool)
        mine = left & cond
        left = left & ~cond
        entry = {"category": name, "rule": rule, "misses": int(mine.sum()), "runs_meeting_rule": int(cond.sum()),
                 "misses_among_them": int((cond & ~captured).sum()), "run_ids": [int(i) for i in ids[mine][:20]]}
        if name == "out of family":
            entry["quantities"] = sorted({q for i in np.flatnonzero(mine) for q in ooff[i]})
        out.append(entry)
    return out


def convergence(run_ids, captured: np.ndarray) -> dict:
    """The capture rate and its Wilson 95 % interval over runs 0..k-1 (in run-id order), k = 1..n."""
    order = np.argsort(np.asarray(run_ids))
    c = np.cumsum(captured[order].astype(int))
    k = np.arange(1, c.size + 1)
    lo, hi = zip(*(wilson_interval(int(s), int(m)) for s, m in zip(c, k))) if c.size else ((), ())
    return {"runs": k.tolist(), "rate": (c / k).tolist(), "lo": list(lo), "hi": list(hi)}


def envelope(cols: dict, captured: np.ndarray, swept: list[str]) -> list[dict]:
    """Capture rate with its Wilson interval per sweep point (the swept values)."""
    keys = list(zip(*(cols[f"d_{s}"] for s in swept)))
    points: dict = {}
    for key, cap in zip(keys, captured):
        points.setdefault(key, []).append(bool(cap))
    out = []
    for key in sorted(points, key=lambda k: tuple(str(v) if isinstance(v, str) else v for v in k)):
        caps = points[key]
        lo, hi = wilson_interval(sum(caps), len(caps))
        out.append({"point": dict(zip(swept, key)), "runs": len(caps), "captured": sum(caps),
                    "capture_rate": sum(caps) / len(caps), "wilson95": [lo, hi]})
    return out
