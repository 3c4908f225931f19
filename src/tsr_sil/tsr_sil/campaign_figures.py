"""Figures of a campaign report (PNG): CDF of the final error, fuel histogram, final error against each
dispersed quantity, the sensitivity ranking."""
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

    fig, ax = plt.subplots(figsize=(6, 4))
    ax.hist(fuel[ok & np.isfinite(fuel)], bins=40)
    ax.set_xlabel("fuel: sum of integral |F| dt [N s]")
    ax.set_ylabel("runs")
    ax.set_title("fuel")
    files.append(_save(fig, out / "fuel_hist.png"))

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
            ax.scatter(x[ok], y[ok], s=4, alpha=0.5)
            bad = ~ok
            if bad.any():
                ax.scatter(x[bad], np.full(bad.sum(), np.nanmax(y) if np.isfinite(y).any() else 1.0), s=8, c="r",
                           marker="x", label="failed/diverged")
            ax.axhline(tol, color="r", ls="--", lw=0.8)
            ax.set_yscale("log")
            ax.set_xlabel(d, fontsize=8)
            ax.tick_params(labelsize=7)
        for ax in axes.ravel()[len(disp):]:
            ax.axis("off")
        fig.suptitle(f"{metric} [m] against each dispersed quantity (x: failed or diverged)")
        fig.tight_layout(rect=(0, 0, 1, 0.97))
        files.append(_save(fig, out / "final_error_scatter.png", layout=False))

    sens = rep["sensitivity"]
    if sens:
        fig, ax = plt.subplots(figsize=(6, 0.35 * len(sens) + 1.2))
        names = [s["name"] for s in sens][::-1]
        ax.barh(names, [s["score"] for s in sens][::-1])
        ax.set_xlabel("share of failure entropy explained" if rep["sensitivity_ranking_by"] == "failure_information"
                      else "|Spearman rho| with the final error")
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
