"""One HTML page of a campaign report: the figures (embedded), the tables, the campaign file and the versions,
readable offline (no scripts, no external files)."""
from __future__ import annotations

import base64
import html
import json
import math
import platform
from pathlib import Path


def _fmt(v) -> str:
    if isinstance(v, float):
        return "nan" if not math.isfinite(v) else f"{v:.6g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return html.escape(str(v))


def _table(rows: list[dict], columns: list[str] | None = None) -> str:
    if not rows:
        return "<p>(none)</p>"
    columns = columns or list(rows[0])
    head = "".join(f"<th>{html.escape(c)}</th>" for c in columns)
    body = "".join("<tr>" + "".join(f"<td>{_fmt(r.get(c, ''))}</td>" for c in columns) + "</tr>" for r in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def _versions(rep: dict) -> list[dict]:
    import numpy

    rows = [{"what": "code version(s) of the rows", "value": ", ".join(rep.get("code_versions", [])) or "?"},
            {"what": "plan hash(es) of the rows", "value": ", ".join(rep.get("plan_hashes", [])) or "?"},
            {"what": "report made with", "value": f"Python {platform.python_version()}, numpy {numpy.__version__}"}]
    try:
        import casadi
        rows.append({"what": "CasADi (report machine)", "value": casadi.__version__})
    except ImportError:
        pass
    return rows


def write_html(rep: dict, figures: list[str], path: Path, campaign_yaml: str | None) -> str:
    lo, hi = rep["success_rate_wilson95"]
    parts = [f"<h1>Campaign {html.escape(str(rep.get('campaign')))}</h1>",
             f"<p><b>{rep['successes']}/{rep['runs']} captured = {rep['success_rate'] * 100:.2f} %</b> (Wilson 95 %: "
             f"{lo * 100:.2f}-{hi * 100:.2f} %); success = status ok and {html.escape(rep['final_error_metric'])} "
             f"&le; {rep['capture_tolerance_m']:g} m. Status: {_fmt(rep['status_counts'])}.</p>"]
    if rep.get("ignored"):
        parts.append(f"<p><b>Ignored while reading:</b> {_fmt('; '.join(rep['ignored']))}</p>")
    pct = []
    for label, key, ikey in (("final error [m]", "final_error_m", "final_error_m_interval95"),
                             ("fuel [N s]", "fuel_total_Ns", "fuel_total_Ns_interval95")):
        for q, v in rep[key].items():
            pct.append({"quantity": label, "percentile": q, "value": v,
                        "95 % interval (order statistics)": rep.get(ikey, {}).get(q, [math.nan, math.nan])})
    parts += ["<h2>Percentiles (runs with status ok)</h2>", _table(pct)]
    if rep.get("nominal"):
        n = rep["nominal"]
        parts.append(f"<p>Nominal run (no dispersion): {html.escape(rep['final_error_metric'])} "
                     f"{_fmt(n.get(rep['final_error_metric']))} m, fuel {_fmt(n.get('fuel_total'))} N s.</p>")
    if rep.get("conditional"):
        parts += ["<h2>Capture with and without a fault</h2>",
                  _table([dict(group=k, **v) for k, v in rep["conditional"].items()])]
    parts += ["<h2>Misses by category (first rule met)</h2>",
              _table(rep.get("failure_categories", []), ["category", "rule", "misses", "runs_meeting_rule",
                                                         "misses_among_them", "run_ids"])]
    if rep.get("envelope"):
        parts += ["<h2>Sweep envelope</h2>", _table([dict(e["point"], runs=e["runs"], captured=e["captured"],
                                                          capture_rate=e["capture_rate"], wilson95=e["wilson95"])
                                                     for e in rep["envelope"]])]
    parts += [f"<h2>Sensitivity ({html.escape(rep['sensitivity_ranking_by'])})</h2>",
              _table(rep["sensitivity"], ["name", "score", "over", "over_runs", "spearman_rho_final_error",
                                          "p_value", "significant"]),
              "<h2>Worst runs</h2>",
              _table(rep["worst_runs"], ["run_id", "seed", "status", "reason", rep["final_error_metric"],
                                         "fuel_total"]),
              "<h2>Figures</h2>"]
    for f in figures:
        data = base64.b64encode(Path(f).read_bytes()).decode()
        parts.append(f"<figure><img src='data:image/png;base64,{data}' alt='{html.escape(Path(f).name)}'>"
                     f"<figcaption>{html.escape(Path(f).name)}</figcaption></figure>")
    parts += ["<h2>Dispersions</h2>", _table([{"name": k, "distribution": v}
                                               for k, v in rep.get("dispersions", {}).items()]),
              "<h2>Versions</h2>", _table(_versions(rep))]
    if campaign_yaml is not None:
        parts += ["<h2>The campaign file</h2>", f"<pre>{html.escape(campaign_yaml)}</pre>"]
    parts.append(f"<details><summary>report.json</summary><pre>{html.escape(json.dumps(rep, indent=1, default=str))}"
                 "</pre></details>")
    style = ("body{font-family:sans-serif;max-width:1100px;margin:auto}table{border-collapse:collapse;font-size:13px}"
             "td,th{border:1px solid #bbb;padding:2px 6px}img{max-width:100%}pre{background:#f4f4f4;padding:6px}")
    path.write_text(f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>campaign "
                    f"{html.escape(str(rep.get('campaign')))}</title><style>{style}</style></head><body>"
                    + "\n".join(parts) + "</body></html>")
    return str(path)
