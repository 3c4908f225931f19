"""`tsr-campaign report results.parquet`: statistics, worst runs, sensitivity ranking and figures.

Success: status ok and final error of C <= the capture tolerance (default: the campaign's, 0.5 m); a run that
failed or diverged counts as a failure. The final error is to the capture point, or, for a campaign truncated
with end_time_s, to the planned C*(t_end). Success rate with a Wilson score 95 % interval; percentiles by
linear interpolation between order statistics (numpy's default, Hyndman-Fan type 7) over the runs that have
the value. Sensitivity: for each dispersed quantity, the share of the failure entropy it explains (mutual
information between the quantity, binned at its quantiles or by category, and the failure indicator, with the
Miller-Madow bias correction, divided by the failure entropy), with the p-value of the G-test of
independence (G = 2 n MI ~ chi^2, B - 1 dof) and "significant" when p < 0.05 / (number of quantities)
(Bonferroni); with no failures (or only failures) the
ranking falls back to |Spearman rho| between the quantity and the final error. Figures (PNG): CDF of the
final error, fuel histogram, final error against each dispersed quantity, the sensitivity ranking.
"""
from __future__ import annotations


from tsr_msgs_py.cli_checks import OneLineParser  # errors: one stderr line, exit 2
import json
import math
import sys
from pathlib import Path

import numpy as np

from .campaign_dispersions import CampaignError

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


def percentiles(values, qs=(50, 95, 99)) -> dict:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {f"P{q}": math.nan for q in qs}
    return {f"P{q}": float(np.percentile(v, q)) for q in qs}


def _entropy(counts: np.ndarray) -> float:
    p = counts[counts > 0] / counts.sum()
    return float(-(p * np.log(p)).sum())


def _bins(values, n: int):
    """Integer bin labels: categories for strings, else quantile bins (ties kept together)."""
    arr = np.asarray(values, dtype=object)
    if any(isinstance(v, str) for v in arr):
        cats = sorted({str(v) for v in arr})
        return np.array([cats.index(str(v)) for v in arr]), cats
    x = np.asarray(values, dtype=float)
    k = int(min(10, max(2, n // 25)))
    edges = np.unique(np.quantile(x, np.linspace(0, 1, k + 1)[1:-1]))
    return np.searchsorted(edges, x, side="right"), edges


def failure_information(values, failed) -> float:
    """Share of the failure entropy explained by the binned quantity (Miller-Madow corrected), in [0, 1]."""
    f = np.asarray(failed, dtype=bool)
    n = f.size
    h_f = _entropy(np.bincount(f.astype(int), minlength=2))
    if n == 0 or h_f == 0:
        return 0.0
    labels, _ = _bins(values, n)
    b = int(labels.max()) + 1
    joint = np.zeros((b, 2))
    np.add.at(joint, (labels, f.astype(int)), 1)
    h_x = _entropy(joint.sum(axis=1))
    h_xf = _entropy(joint.ravel())
    mi = h_x + h_f - h_xf
    used_x = int((joint.sum(axis=1) > 0).sum())
    mi -= (used_x - 1) * (2 - 1) / (2 * n)  # Miller-Madow bias of the plug-in estimate
    return float(max(0.0, mi) / h_f)


def independence_p_value(values, failed) -> float:
    """p-value of the G-test that the binned quantity and the failure indicator are independent."""
    from scipy.stats import chi2

    f = np.asarray(failed, dtype=bool)
    n = f.size
    labels, _ = _bins(values, n)
    b = int(labels.max()) + 1 if n else 0
    if n == 0 or b < 2 or f.all() or not f.any():
        return 1.0
    joint = np.zeros((b, 2))
    np.add.at(joint, (labels, f.astype(int)), 1)
    joint = joint[joint.sum(axis=1) > 0]
    if joint.shape[0] < 2:
        return 1.0
    mi = _entropy(joint.sum(axis=1)) + _entropy(joint.sum(axis=0)) - _entropy(joint.ravel())
    return float(chi2.sf(2 * n * mi, joint.shape[0] - 1))


def spearman(x, y) -> float:
    from scipy.stats import spearmanr

    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 3 or np.ptp(x[ok]) == 0 or np.ptp(y[ok]) == 0:
        return 0.0
    return float(spearmanr(x[ok], y[ok]).statistic)


def analyse(table, tolerance: float | None = None) -> dict:
    """The report as a dict (see the module doc)."""
    meta = json.loads((table.schema.metadata or {}).get(b"tsr_campaign", b"{}"))
    tol = float(tolerance if tolerance is not None else meta.get("capture_tolerance_m", 0.5))
    truncated = meta.get("end_time_s") is not None
    metric = "final_error_C_plan_m" if truncated else "final_error_C_m"
    cols = {name: table.column(name).to_pylist() for name in table.column_names}
    n = table.num_rows
    status = np.array(cols["status"], dtype=object)
    err = np.array(cols[metric], dtype=float)
    ok = status == "ok"
    success = ok & np.isfinite(err) & (err <= tol)
    k = int(success.sum())
    lo, hi = wilson_interval(k, n)
    fuel = np.array(cols["fuel_total"], dtype=float)
    disp = [c[2:] for c in table.column_names if c.startswith("d_")]
    failed = ~success
    sens = []
    for name in disp:
        vals = cols[f"d_{name}"]
        distinct = {v for v in vals if v is not None}
        if len(distinct) <= 1:
            continue
        idx = [i for i, v in enumerate(vals) if v is not None]
        v_sel = [vals[i] for i in idx]
        info = failure_information(v_sel, failed[idx])
        numeric = not any(isinstance(v, str) for v in v_sel)
        rho = spearman(v_sel, err[idx]) if numeric else 0.0
        entry = {"name": name, "failure_information": info, "spearman_rho_final_error": rho}
        labels, edges = _bins(v_sel, len(v_sel))
        rates = []
        for b in range(int(labels.max()) + 1):
            m = labels == b
            if m.any():
                label = (edges[b] if not numeric else
                         f"[{min(np.asarray(v_sel, float)[m]):.4g}, {max(np.asarray(v_sel, float)[m]):.4g}]")
                rates.append({"bin": str(label), "runs": int(m.sum()), "failure_rate": float(failed[idx][m].mean())})
        entry["failure_rate_by_bin"] = rates
        sens.append(entry)
    by_failures = 0 < int(failed.sum()) < n
    key = (lambda e: e["failure_information"]) if by_failures else (lambda e: abs(e["spearman_rho_final_error"]))
    sens.sort(key=lambda e: (-key(e), e["name"]))
    for e in sens:
        e["score"] = key(e)
    if by_failures and sens:
        # significance: G-test of independence of the binned quantity and the failure indicator
        # (G = 2 n MI_plug-in ~ chi^2 with B - 1 degrees of freedom), Bonferroni over the quantities ranked
        for e in sens:
            vals = cols[f"d_{e['name']}"]
            sel = [i for i, v in enumerate(vals) if v is not None]
            e["p_value"] = independence_p_value([vals[i] for i in sel], failed[sel])
            e["significant"] = bool(e["p_value"] < 0.05 / len(sens))
    order = sorted(range(n), key=lambda i: (status[i] == "ok", -(err[i] if np.isfinite(err[i]) else math.inf)))
    worst = []
    for i in order[:10]:
        worst.append({"run_id": int(cols["run_id"][i]), "seed": int(cols["seed"][i]), "status": str(status[i]),
                      "reason": cols["reason"][i], metric: float(err[i]), "fuel_total": float(fuel[i]),
                      "dispersed": {d: cols[f"d_{d}"][i] for d in disp}})
    counts = {s: int((status == s).sum()) for s in sorted(set(status))}
    return {"campaign": meta.get("name"), "runs": n, "status_counts": counts, "capture_tolerance_m": tol,
            "final_error_metric": metric, "successes": k, "success_rate": k / n if n else math.nan,
            "success_rate_wilson95": [lo, hi], "final_error_m": percentiles(err[ok]), "fuel_total_Ns": percentiles(
                fuel[ok]), "fuel_per_thruster_P50_Ns": {t: percentiles(np.array(cols[f"fuel_{t}"], float)[ok])["P50"]
                                                        for t in ("F_Bx", "F_Bz", "F_M")},
            "sensitivity_ranking_by": "failure_information" if by_failures else "abs_spearman_rho_final_error",
            "sensitivity": sens, "worst_runs": worst, "dispersions": meta.get("dispersions", {})}


def format_report(rep: dict) -> str:
    lo, hi = rep["success_rate_wilson95"]
    fe, fu = rep["final_error_m"], rep["fuel_total_Ns"]
    lines = [f"campaign {rep['campaign']}: {rep['runs']} runs, status {rep['status_counts']}",
             f"success (status ok and {rep['final_error_metric']} <= {rep['capture_tolerance_m']:g} m): "
             f"{rep['successes']}/{rep['runs']} = {rep['success_rate'] * 100:.2f} % "
             f"(Wilson 95 %: {lo * 100:.2f} - {hi * 100:.2f} %)",
             f"final error [m]: P50 {fe['P50']:.4g}, P95 {fe['P95']:.4g}, P99 {fe['P99']:.4g}",
             f"fuel [N s]: P50 {fu['P50']:.4g}, P95 {fu['P95']:.4g}, P99 {fu['P99']:.4g}",
             f"sensitivity ({rep['sensitivity_ranking_by']}):"]
    for s in rep["sensitivity"][:8]:
        sig = ""
        if "p_value" in s:
            sig = f", G-test p {s['p_value']:.2g}{' significant' if s['significant'] else ''}"
        lines.append(f"  {s['name']:22s} {s['score']:.3f}  (rho with final error {s['spearman_rho_final_error']:+.2f}{sig})")
    lines.append("worst runs:")
    for w in rep["worst_runs"][:5]:
        lines.append(f"  run {w['run_id']} seed {w['seed']} {w['status']}: {w[rep['final_error_metric']]:.4g} m"
                     + (f" ({w['reason']})" if w["reason"] else ""))
    return "\n".join(lines)


def add_arguments(p) -> None:
    p.add_argument("results", type=Path, help="results.parquet (directory of parts, or one file)")
    p.add_argument("--out", type=Path, default=None, help="where report.json and the PNGs go "
                   "(default: report/ beside the results)")
    p.add_argument("--tolerance", type=float, default=None, help="capture tolerance [m] (default: the campaign's)")
    p.add_argument("--json", action="store_true", help="print the report as one JSON object")


def command(args) -> int:
    """`tsr-campaign report` with parsed arguments."""
    from .campaign_figures import figures
    from .campaign_store import read_results

    try:
        if args.tolerance is not None and not args.tolerance > 0:
            raise CampaignError(f"--tolerance {args.tolerance} must be > 0")
        table = read_results(args.results)
        if table.num_rows == 0:
            raise CampaignError(f"{args.results}: no rows")
    except CampaignError as exc:
        print(f"tsr-campaign report: {exc}", file=sys.stderr)
        return 2
    rep = analyse(table, args.tolerance)
    out = args.out or args.results.resolve().parent / "report"
    rep["figures"] = figures(table, rep, out)
    (out / "report.json").write_text(json.dumps(rep, indent=1, default=str))
    print(json.dumps(rep, default=str) if args.json else format_report(rep) + f"\nreport and figures in {out}")
    return 0


def main(argv=None) -> int:
    """`tsr-campaign report ARGS` (the same as the subcommand)."""
    p = OneLineParser(prog="tsr-campaign report", description="campaign statistics and figures")
    add_arguments(p)
    return command(p.parse_args(argv))
