"""Figures of a campaign report (PNG): CDF of the final error, fuel histogram (P50/P95/P99 lines, the nominal
run), final error against each dispersed quantity (captured / missed / failed marked), the sensitivity ranking
(significant quantities marked, p-values), the capture rate against the number of runs (convergence), and for a
sweep the capture envelope."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np


def figures(table, rep: dict, out: Path) -> list[str]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    metric, tol = rep["final_error_metric"], rep["capture_tolerance_m"]
    status = np.array(table.column("status").to_pylist(), dtype=object)
    err = np.array(table.column(metric).to_pylist(), dtype=float)
    ok = (status == "ok") & np.isfinite(err)
    fuel = np.array(table.column("fuel_total").to_pylist(), dtype=float)
    files = []

    fig, ax = plt.subplots(figsize=(6, 4))
    e = np.sort(err[ok])
    if e.size:
        ax.step(np.maximum(e, 1e-6), np.arange(1, e.size + 1) / table.num_rows, where="post")
    ax.axvline(tol, color="r", ls="--", label=f"capture tolerance {tol:g} m")
    ax.set_xscale("log")
    ax.set_xlabel(f"{metric} [m]")
    ax.set_ylabel("fraction of runs")
    ax.set_title(f"CDF of the final error ({rep['runs']} runs, {rep['success_rate'] * 100:.1f} % success)")
    ax.legend()
    ax.grid(True, which="both", alpha=0.3)
    files.append(_save(fig, out / "final_error_cdf.png"))

    captured = ok & (err <= tol)
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.hist(fuel[ok & np.isfinite(fuel)], bins=40, color="0.6")
    for (name, v), style in zip(rep["fuel_total_Ns"].items(), ("-", "--", ":")):
        if np.isfinite(v):
            ax.axvline(v, color="k", ls=style, lw=1, label=f"{name} {v:.4g} N s")
    nominal = rep.get("nominal") or {}
    if np.isfinite(nominal.get("fuel_total", math.nan)):
        ax.axvline(nominal["fuel_total"], color="tab:green", lw=2, label=f"nominal run {nominal['fuel_total']:.4g} N s")
    ax.set_xlabel("fuel: sum of integral |F| dt [N s]")
    ax.set_ylabel("runs")
    ax.set_title("fuel (runs with status ok)")
    ax.legend(fontsize=8)
    files.append(_save(fig, out / "fuel_hist.png"))

    conv = rep.get("convergence") or {}
    if conv.get("runs"):
        fig, ax = plt.subplots(figsize=(6, 4))
        k = np.array(conv["runs"])
        ax.fill_between(k, np.array(conv["lo"]) * 100, np.array(conv["hi"]) * 100, alpha=0.3,
                        label="Wilson 95 % interval")
        ax.plot(k, np.array(conv["rate"]) * 100, label="capture rate over runs 0..k-1")
        ax.set_xlabel("runs k (in run-id order)")
        ax.set_ylabel("capture rate [%]")
        ax.set_title("convergence of the estimate")
        ax.legend(fontsize=8)
        ax.grid(True, alpha=0.3)
        files.append(_save(fig, out / "convergence.png"))

    env = rep.get("envelope") or []
    if env:
        files.append(_envelope(plt, env, rep["sweep"], out / "envelope.png"))

    disp = [c[2:] for c in table.column_names if c.startswith("d_")]
    disp = [d for d in disp if len({v for v in table.column(f"d_{d}").to_pylist()}) > 1]
    if disp:
        ncol = min(4, len(disp))
        nrow = math.ceil(len(disp) / ncol)
        fig, axes = plt.subplots(nrow, ncol, figsize=(3.2 * ncol, 2.6 * nrow), squeeze=False)
        for ax, d in zip(axes.ravel(), disp):
            vals = table.column(f"d_{d}").to_pylist()
            if any(isinstance(v, str) for v in vals):
                cats = sorted({str(v) for v in vals})
                x = np.array([cats.index(str(v)) for v in vals], dtype=float)
                ax.set_xticks(range(len(cats)), cats)
            else:
                x = np.array(vals, dtype=float)
            y = np.where(np.isfinite(err), np.maximum(err, 1e-6), np.nan)
            ax.scatter(x[captured], y[captured], s=4, alpha=0.5, c="tab:blue", label="captured")
            missed = ok & ~captured
            ax.scatter(x[missed], y[missed], s=14, c="tab:orange", marker="^", label="missed")
            bad = ~ok
            if bad.any():
                ax.scatter(x[bad], np.full(bad.sum(), np.nanmax(y) if np.isfinite(y).any() else 1.0), s=14, c="r",
                           marker="x", label="failed/diverged")
            ax.axhline(tol, color="r", ls="--", lw=0.8)
            ax.set_yscale("log")
            ax.set_xlabel(d, fontsize=8)
            ax.tick_params(labelsize=7)
        for ax in axes.ravel()[len(disp):]:
            ax.axis("off")
        handles, labels = axes.ravel()[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="upper right", fontsize=8)
        fig.suptitle(f"{metric} [m] against each dispersed quantity (orange: missed, red x: failed or diverged)")
        fig.tight_layout(rect=(0, 0, 1, 0.97))
        files.append(_save(fig, out / "final_error_scatter.png", layout=False))

    sens = rep["sensitivity"]
    if sens:
        fig, ax = plt.subplots(figsize=(6, 0.35 * len(sens) + 1.2))
        names = [s["name"] + (f" ({s['over']})" if s.get("over", "all runs") != "all runs" else "")
                 for s in sens][::-1]
        sig = [s.get("significant", False) for s in sens][::-1]
        bars = ax.barh(names, [s["score"] for s in sens][::-1],
                       color=["tab:red" if g else "tab:gray" for g in sig])
        for bar, s_ in zip(bars, sens[::-1]):
            if "p_value" in s_:
                ax.annotate(f" p={s_['p_value']:.1g}", (bar.get_width(), bar.get_y() + bar.get_height() / 2),
                            va="center", fontsize=7)
        ax.set_xlabel("share of failure entropy explained" if rep["sensitivity_ranking_by"] == "failure_information"
                      else "|Spearman rho| with the final error")
        if any("p_value" in s_ for s_ in sens):
            ax.set_title("sensitivity ranking (red: significant, G-test, Bonferroni 5 %)")
        else:
            ax.set_title("sensitivity ranking")
        files.append(_save(fig, out / "sensitivity.png"))
    return files


def _save(fig, path: Path, layout: bool = True) -> str:
    if layout:
        fig.tight_layout()
    fig.savefig(path, dpi=110)
    import matplotlib.pyplot as plt
    plt.close(fig)
    return str(path)


def _envelope(plt, env: list, swept: list, path: Path) -> str:
    """Capture rate with its Wilson interval against one swept value, or a grid of two (colour: rate)."""
    if len(swept) == 1:
        name = swept[0]
        x = [e["point"][name] for e in env]
        numeric = all(isinstance(v, (int, float)) for v in x)
        pos = np.array(x, dtype=float) if numeric else np.arange(len(x))
        rate = np.array([e["capture_rate"] for e in env]) * 100
        lo = np.array([e["wilson95"][0] for e in env]) * 100
        hi = np.array([e["wilson95"][1] for e in env]) * 100
        fig, ax = plt.subplots(figsize=(6, 4))
        ax.errorbar(pos, rate, yerr=[rate - lo, hi - rate], fmt="o-", capsize=3)
        if not numeric:
            ax.set_xticks(pos, [str(v) for v in x])
        ax.set_xlabel(name)
        ax.set_ylabel("capture rate [%] (Wilson 95 %)")
        ax.set_title(f"capture envelope over {name} ({env[0]['runs']} runs per point)")
        ax.grid(True, alpha=0.3)
        return _save(fig, path)
    a, b = swept
    xs = sorted({e["point"][a] for e in env})
    ys = sorted({e["point"][b] for e in env})
    grid = np.full((len(ys), len(xs)), np.nan)
    for e in env:
        grid[ys.index(e["point"][b]), xs.index(e["point"][a])] = e["capture_rate"] * 100
    fig, ax = plt.subplots(figsize=(6, 4.5))
    im = ax.imshow(grid, origin="lower", aspect="auto", vmin=0, vmax=100, cmap="RdYlGn")
    for e in env:
        i, j = ys.index(e["point"][b]), xs.index(e["point"][a])
        ax.text(j, i, f"{e['capture_rate'] * 100:.0f}\n[{e['wilson95'][0] * 100:.0f}-{e['wilson95'][1] * 100:.0f}]",
                ha="center", va="center", fontsize=7)
    ax.set_xticks(range(len(xs)), [f"{v:.3g}" if isinstance(v, float) else str(v) for v in xs])
    ax.set_yticks(range(len(ys)), [f"{v:.3g}" if isinstance(v, float) else str(v) for v in ys])
    ax.set_xlabel(a)
    ax.set_ylabel(b)
    fig.colorbar(im, label="capture rate [%]")
    ax.set_title(f"capture envelope ({env[0]['runs']} runs per point; Wilson 95 % in brackets)")
    return _save(fig, path)
