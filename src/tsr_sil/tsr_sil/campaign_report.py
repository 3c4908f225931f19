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
from .campaign_stats import (FAULT_QUANTITIES, Z95, applies, convergence, envelope, failure_categories, fault_present,  # noqa: F401
                             percentile_intervals, wilson_interval)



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
    specs = meta.get("dispersion_specs", {})
    swept = list(meta.get("sweep", []))
    sens = []
    for name in disp:
        vals = cols[f"d_{name}"]
        where = applies(name, cols, n)  # the fault's value and timing: over the faulted runs only
        idx = [i for i, v in enumerate(vals) if v is not None and where[i]]
        v_sel = [vals[i] for i in idx]
        if len(set(v_sel)) <= 1 or name in swept:
            continue
        info = failure_information(v_sel, failed[idx])
        numeric = not any(isinstance(v, str) for v in v_sel)
        rho = spearman(v_sel, err[idx]) if numeric else 0.0
        entry = {"name": name, "failure_information": info, "spearman_rho_final_error": rho, "over_runs": len(idx),
                 "over": "runs with a fault" if len(idx) < n and name in FAULT_QUANTITIES else "all runs"}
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
            where = applies(e["name"], cols, n)
            sel = [i for i, v in enumerate(vals) if v is not None and where[i]]
            e["p_value"] = independence_p_value([vals[i] for i in sel], failed[sel])
            e["significant"] = bool(e["p_value"] < 0.05 / len(sens))
    order = sorted(range(n), key=lambda i: (status[i] == "ok", -(err[i] if np.isfinite(err[i]) else math.inf)))
    worst = []
    for i in order[:10]:
        worst.append({"run_id": int(cols["run_id"][i]), "seed": int(cols["seed"][i]), "status": str(status[i]),
                      "reason": cols["reason"][i], metric: float(err[i]), "fuel_total": float(fuel[i]),
                      "dispersed": {d: cols[f"d_{d}"][i] for d in disp}})
    counts = {s: int((status == s).sum()) for s in sorted(set(status))}
    present = fault_present(cols, n)
    conditional = {}
    for label, m in (("with a fault", present), ("without a fault", ~present)):
        if m.any():
            kk, nn = int(success[m].sum()), int(m.sum())
            conditional[label] = {"runs": nn, "successes": kk, "success_rate": kk / nn,
                                  "success_rate_wilson95": list(wilson_interval(kk, nn))}
    conv = convergence(cols["run_id"], success)
    step = max(1, n // 200)
    extra = {"final_error_m_interval95": percentile_intervals(err[ok]),
             "fuel_total_Ns_interval95": percentile_intervals(fuel[ok]),
             "failure_categories": failure_categories(cols, success, specs), "conditional": conditional,
             "convergence": {k: v[step - 1::step] for k, v in conv.items()},
             "code_versions": sorted({v for v in cols.get("code_version", []) if v}),
             "plan_hashes": sorted({v for v in cols.get("plan_hash", []) if v})}
    if swept:
        extra["sweep"] = swept
        extra["envelope"] = envelope(cols, success, swept)
    return {"campaign": meta.get("name"), "runs": n, "status_counts": counts, "capture_tolerance_m": tol,
            "final_error_metric": metric, "successes": k, "success_rate": k / n if n else math.nan,
            "success_rate_wilson95": [lo, hi], "final_error_m": percentiles(err[ok]), "fuel_total_Ns": percentiles(
                fuel[ok]), "fuel_per_thruster_P50_Ns": {t: percentiles(np.array(cols[f"fuel_{t}"], float)[ok])["P50"]
                                                        for t in ("F_Bx", "F_Bz", "F_M")},
            "sensitivity_ranking_by": "failure_information" if by_failures else "abs_spearman_rho_final_error",
            "sensitivity": sens, "worst_runs": worst, "dispersions": meta.get("dispersions", {}), **extra}


def format_report(rep: dict) -> str:
    lo, hi = rep["success_rate_wilson95"]
    fe, fu = rep["final_error_m"], rep["fuel_total_Ns"]
    lines = [f"campaign {rep['campaign']}: {rep['runs']} runs, status {rep['status_counts']}",
             f"success (status ok and {rep['final_error_metric']} <= {rep['capture_tolerance_m']:g} m): "
             f"{rep['successes']}/{rep['runs']} = {rep['success_rate'] * 100:.2f} % "
             f"(Wilson 95 %: {lo * 100:.2f} - {hi * 100:.2f} %)",
             f"final error [m]: P50 {fe['P50']:.4g}, P95 {fe['P95']:.4g}, P99 {fe['P99']:.4g}",
             f"fuel [N s]: P50 {fu['P50']:.4g}, P95 {fu['P95']:.4g}, P99 {fu['P99']:.4g}",
             "percentile 95 % intervals (order statistics): " + ", ".join(
                 f"{k} {q}: [{v[0]:.4g}, {v[1]:.4g}]" for k, key in (("error", "final_error_m_interval95"),
                                                                 ("fuel", "fuel_total_Ns_interval95"))
                 for q, v in rep.get(key, {}).items()),
             "misses by category: " + ", ".join(
                 f"{c['category']} {c['misses']} (rule met by {c['runs_meeting_rule']} runs, "
                 f"{c['misses_among_them']} of them miss)" for c in rep.get("failure_categories", []) if c["misses"]),
             f"sensitivity ({rep['sensitivity_ranking_by']}):"]
    if rep.get("envelope"):
        lines[-1:-1] = ["envelope (capture rate per sweep point, Wilson 95 %): " + "; ".join(
            f"{', '.join(f'{k}={v:g}' if isinstance(v, float) else f'{k}={v}' for k, v in e['point'].items())}: "
            f"{e['captured']}/{e['runs']} = {e['capture_rate'] * 100:.1f} % ({e['wilson95'][0] * 100:.1f}-"
            f"{e['wilson95'][1] * 100:.1f} %)" for e in rep["envelope"])]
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
    from tsr_msgs_py.cli_checks import UsageError, check_out_dir

    from .campaign_figures import figures
    from .campaign_store import read_results

    problems: list[str] = []
    try:
        if args.tolerance is not None and not (args.tolerance > 0 and math.isfinite(args.tolerance)):
            raise CampaignError(f"--tolerance {args.tolerance} must be a finite number > 0")
        out = args.out or args.results.resolve().parent / "report"
        try:
            check_out_dir(out)
        except UsageError as exc:
            raise CampaignError(str(exc)) from None
        table = read_results(args.results, problems)
        if table.num_rows == 0:
            raise CampaignError(f"{args.results}: no rows")
    except CampaignError as exc:
        print(f"tsr-campaign report: {exc}", file=sys.stderr)
        return 2
    if problems:
        print(f"tsr-campaign report: ignored: {'; '.join(problems)[:400]}", file=sys.stderr)
    rep = analyse(table, args.tolerance)
    rep["ignored"] = problems
    beside = args.results.resolve().parent if args.results.is_dir() else None
    if beside is not None and (beside / "nominal.json").is_file():
        try:
            rep["nominal"] = json.loads((beside / "nominal.json").read_text())
        except ValueError:
            pass
    from .campaign_html import write_html

    rep["figures"] = figures(table, rep, out)
    rep["html"] = str(out / "report.html")
    (out / "report.json").write_text(json.dumps(rep, indent=1, default=str))
    source = beside / "campaign.yaml" if beside is not None else None
    write_html(rep, rep["figures"], out / "report.html",
               source.read_text(errors="replace") if source and source.is_file() else None)
    print(json.dumps(rep, default=str) if args.json else format_report(rep) + f"\nreport and figures in {out}")
    return 0


def main(argv=None) -> int:
    """`tsr-campaign report ARGS` (the same as the subcommand)."""
    p = OneLineParser(prog="tsr-campaign report", description="campaign statistics and figures")
    add_arguments(p)
    return command(p.parse_args(argv))
