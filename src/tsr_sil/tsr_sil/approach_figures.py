"""`tsr-approach-figures`: the approach study's figures (PNG, matplotlib Agg), docs/approach.md section 11.

  line_shape.png       the line (P, beads, C) every 20 s of a tether-aware flight on beads, with the chord P-C
                       and the capture point (bead positions are truth: used for the figure only)
  tensions.png         line tension at C and at P against time, tether-aware against the chapter's method on
                       beads: the peak over every integrator substep of each control period
  campaign_miss.png    the 200-run campaign (bench/approach_campaign.py rows, JSON lines): ECDFs of C's error at
                       t_f and of the peak tension max(T_C, T_P), faulted runs apart, the 0.5 m and 2 N lines,
                       and the two against each other

The flights are the core loop's (tsr_sil.fly) with an observer that reads the plant after every period; the
controllers see only what they see in any run.
"""
from __future__ import annotations

import dataclasses
import json
import math
import sys
from pathlib import Path

import numpy as np

FIGURES = ("shape", "tensions", "campaign")
DEFAULT_CAMPAIGN = Path("docs/campaign/truth_dispersions/runs_tether_aware_shipped.jsonl")
CAPTURE_TOLERANCE_M = 0.5
TENSION_LIMIT_N = 2.0  # issue 15's snap-load target
TENSION_FLOOR_PLOT_N = 1e-3  # a slack period (0 N) is drawn here on the log axis
NS = 1_000_000_000


# --------------------------------------------------------------------------------------------- recording
@dataclasses.dataclass
class FlightRecord:
    """What the observer read from the plant: per state (t_0 and after each period) the time, C, and the peak
    line tension over the substeps of the period that ended there (C end, P end; beads only); the line's points
    (P, beads, C) at every multiple of `snapshot_s` and at the last state."""

    snapshot_s: float
    t: list = dataclasses.field(default_factory=list)
    r_C: list = dataclasses.field(default_factory=list)
    peak_C_N: list = dataclasses.field(default_factory=list)
    peak_P_N: list = dataclasses.field(default_factory=list)
    snapshots: dict = dataclasses.field(default_factory=dict)  # t [s] -> (M, 2) points
    _last: tuple | None = None

    def __call__(self, plant) -> None:
        t_ns = plant.t_ns
        t = t_ns * 1e-9
        self.t.append(t)
        pts = plant.tether_points()
        self.r_C.append(pts[-1].copy())
        b = plant.beads
        self.peak_C_N.append(float(b.tension_max[-1]) if b is not None else math.nan)
        self.peak_P_N.append(float(b.tension_max[0]) if b is not None else math.nan)
        step = int(round(self.snapshot_s * NS))
        if step > 0 and t_ns % step == 0:
            self.snapshots[t] = pts.copy()
        self._last = (t, pts.copy())

    def finish(self) -> "FlightRecord":
        if self._last is not None:
            self.snapshots.setdefault(self._last[0], self._last[1])
        return self

    def arrays(self):
        return np.array(self.t), np.array(self.r_C).reshape(-1, 2), np.array(self.peak_C_N), np.array(self.peak_P_N)


def fly_recorded(spec, snapshot_s: float = 20.0):
    """(RunSummary, FlightRecord) of `spec` flown by the core loop."""
    import tsr_sil

    rec = FlightRecord(snapshot_s)
    summary = tsr_sil.fly(spec, observer=rec)
    return summary, rec.finish()


def flight_specs(beads: int, tf_s: float) -> dict:
    """The two flights of the figures: tether-aware (estimator, typical navigation noise, as §8) and the chapter's
    method (coupled plan, coordinated control), both on beads from the deviations (SpecError: a bad value)."""
    from tsr_plant.navigation import TYPICAL_DEPLOYER_NOISE_STD, TYPICAL_NAV_NOISE_STD

    from .spec import RunSpec

    sensors = {"nav_noise_std": list(TYPICAL_NAV_NOISE_STD), "deployer_noise_std": list(TYPICAL_DEPLOYER_NOISE_STD)}
    return {"tether-aware": RunSpec(approach="tether-aware", plant_model="beads", beads=beads, deviation=True,
                                    tf_s=tf_s, sensors=sensors),
            "chapter": RunSpec(plant_model="beads", beads=beads, deviation=True, tf_s=tf_s, plan_model="coupled",
                               controller="coordinated")}


# --------------------------------------------------------------------------------------------- figures
def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _save(fig, path: Path) -> str:
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    _plt().close(fig)
    return str(path)


def shape_figure(rec: FlightRecord, summary: dict, path: Path, title: str) -> str:
    """The line every snapshot (colour = time), its chord P-C dashed, C's path, the capture point."""
    from tsr_msgs_py.metrics import CAPTURE_POINT_XZ_M

    plt = _plt()
    from matplotlib import cm, colors

    t, r_c, _, _ = rec.arrays()
    times = sorted(rec.snapshots)
    norm = colors.Normalize(vmin=0.0, vmax=max(times) if times else 1.0)
    cmap = colors.ListedColormap(plt.get_cmap("viridis")(np.linspace(0.0, 0.88, 256)))  # no pale yellow end
    fig, ax = plt.subplots(figsize=(8, 7))
    ax.plot(r_c[:, 0], r_c[:, 1], color="0.75", lw=1, zorder=1, label="C's path")
    for ts in times:
        pts = rec.snapshots[ts]
        c = cmap(norm(ts))
        ax.plot(pts[:, 0], pts[:, 1], "-", color=c, lw=1.6, marker=".", ms=3, zorder=3)
        ax.plot([pts[0, 0], pts[-1, 0]], [pts[0, 1], pts[-1, 1]], "--", color=c, lw=0.8, zorder=2)
    for group in _label_groups(times, rec.snapshots, min_gap_m=60.0):
        pts = rec.snapshots[group[0]]
        text = f"{group[0]:g} s" if len(group) == 1 else f"{group[0]:g}-{group[-1]:g} s"
        ax.annotate(text, pts[-1], textcoords="offset points", xytext=(-8, 4), ha="right", fontsize=8,
                    color=cmap(norm(group[0])))
    cap = CAPTURE_POINT_XZ_M
    ax.plot(*cap, marker="*", ms=16, color="tab:red", ls="none", zorder=5, label=f"capture point ({cap[0]:g}, {cap[1]:g}) m")
    ax.plot(0, 0, marker="s", ms=7, color="k", ls="none", zorder=5, label="P (deployer)")
    ax.plot([], [], "-", color="0.3", marker=".", label="line: P, beads, C (truth)")
    ax.plot([], [], "--", color="0.3", lw=0.8, label="chord P-C")
    ax.set_aspect("equal")
    ax.set_xlabel("x (along-track) [m]")
    ax.set_ylabel("z (radial) [m]")
    ax.grid(True, alpha=0.3)
    cb = fig.colorbar(cm.ScalarMappable(norm=norm, cmap=cmap), ax=ax, shrink=0.8)
    cb.set_label("time [s]")
    cap_info = summary.get("capture") or {}
    tether = summary.get("tether") or {}
    ax.set_title(f"{title}\nC at t_f {_fmt_m(cap_info.get('error_C_at_tf_m'))}, at the end "
                 f"{_fmt_m(cap_info.get('error_C_end_m'))} from the capture point; max bow "
                 f"{tether.get('max_bow_m', math.nan):.0f} m", fontsize=10)
    ax.legend(loc="lower left", fontsize=8)
    return _save(fig, path)


def _label_groups(times, snapshots, min_gap_m: float) -> list:
    """Snapshot times grouped so that C's labels are >= min_gap_m apart (t = 0 unlabelled: C is at P)."""
    groups = []
    for ts in times:
        if ts <= 0:
            continue
        c = snapshots[ts][-1]
        if groups and np.hypot(*(c - snapshots[groups[-1][0]][-1])) < min_gap_m:
            groups[-1].append(ts)
        else:
            groups.append([ts])
    return groups


def _fmt_m(v) -> str:
    return "n/a" if v is None else f"{v:.3f} m"


def tension_figure(flights: dict, path: Path, tf_s: float, beads: int) -> str:
    """Per-period substep peak tension at C (top) and at P (bottom) for each flight {label: (summary, record)}."""
    plt = _plt()
    fig, axes = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    styles = {"tether-aware": dict(color="tab:blue", lw=1.0), "chapter": dict(color="tab:orange", lw=1.0)}
    for ax, end, idx in ((axes[0], "C", 2), (axes[1], "P", 3)):
        top = TENSION_LIMIT_N
        for label, (summary, rec) in sorted(flights.items(), key=lambda kv: kv[0] != "chapter"):  # chapter below
            arr = rec.arrays()
            t, peak = arr[0][1:], arr[idx][1:]  # the state at t_0 ends no period
            tether = summary.get("tether") or {}
            run_peak = tether.get(f"peak_substep_tension_{end}_N")
            name = f"{label}: peak {run_peak:.2f} N" if run_peak is not None else label
            ax.plot(t, np.maximum(peak, TENSION_FLOOR_PLOT_N), label=name, **styles.get(label, {}))
            top = max(top, float(np.nanmax(peak)) if peak.size else top)
        ax.axhline(TENSION_LIMIT_N, color="tab:red", ls="--", lw=1, label=f"{TENSION_LIMIT_N:g} N target")
        ax.axvline(tf_s, color="0.4", ls=":", lw=1, label=f"t_f = {tf_s:g} s")
        ax.set_yscale("log")
        ax.set_ylim(TENSION_FLOOR_PLOT_N * 0.8, top * 30)  # headroom for the legend
        ax.set_ylabel(f"tension at {end} [N]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8, loc="upper center", ncol=4, framealpha=0.9)
    axes[0].set_title(f"line tension, peak over the substeps of each 0.1 s period (beads N = {beads}, from the "
                      f"deviations)\nslack (0 N) drawn at {TENSION_FLOOR_PLOT_N:g} N", fontsize=10)
    axes[1].set_xlabel("time [s]")
    return _save(fig, path)


def read_campaign(path: Path) -> dict:
    """Columns of a campaign's JSON lines: fault, status, error_tf_m, error_end_m, peak (max(T_C, T_P)), captured.
    ValueError names the line that is not a campaign row."""
    rows = []
    with open(path) as f:
        for i, line in enumerate(f, 1):
            if not line.strip():
                continue
            try:
                r = json.loads(line)
                rows.append((bool(r["fault"]), str(r["status"]), _float(r.get("error_tf_m")),
                             _float(r.get("error_end_m")), max(_float(r.get("peak_T_C_N")), _float(r.get("peak_T_P_N"))),
                             bool(r["captured"])))
            except (ValueError, KeyError, TypeError) as exc:
                raise ValueError(f"{path}:{i}: not a campaign row ({exc.__class__.__name__}: {exc})") from None
    if not rows:
        raise ValueError(f"{path}: no campaign rows")
    fault, status, err, err_end, peak, captured = (np.array(c) for c in zip(*rows))
    return {"source": Path(path).name, "fault": fault.astype(bool), "status": status, "error_tf_m": err.astype(float),
            "error_end_m": err_end.astype(float), "peak_N": peak.astype(float), "captured": captured.astype(bool)}


def _float(v) -> float:
    return math.nan if v is None else float(v)


def campaign_counts(c: dict) -> dict:
    """The numbers the figure shows (per group: runs, captured, peak <= 2 N, both; failed = no finite error)."""
    out = {}
    for name, m in (("no fault", ~c["fault"]), ("fault", c["fault"]), ("all", np.ones_like(c["fault"]))):
        ok = m & np.isfinite(c["error_tf_m"]) & (c["status"] == "ok")
        low = ok & (c["peak_N"] <= TENSION_LIMIT_N)
        out[name] = {"runs": int(m.sum()), "failed": int((m & ~ok).sum()), "captured": int((m & c["captured"]).sum()),
                     "peak_within_limit": int(low.sum()), "captured_and_within_limit": int((low & c["captured"]).sum()),
                     "error_tf_median_m": float(np.median(c["error_tf_m"][ok])) if ok.any() else None,
                     "peak_median_N": float(np.median(c["peak_N"][ok])) if ok.any() else None}
    return out


def campaign_figure(c: dict, path: Path, source: str) -> str:
    plt = _plt()
    counts = campaign_counts(c)
    ok = np.isfinite(c["error_tf_m"]) & (c["status"] == "ok") & np.isfinite(c["peak_N"])
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.8))
    groups = (("no fault", ~c["fault"] & ok, "tab:blue", "o"), ("fault", c["fault"] & ok, "tab:red", "x"))
    for ax, key, limit, unit, what in ((axes[0], "error_tf_m", CAPTURE_TOLERANCE_M, "m", "C's error at t_f"),
                                       (axes[1], "peak_N", TENSION_LIMIT_N, "N", "peak tension max(T_C, T_P)")):
        for name, m, color, marker in groups:
            v = np.sort(c[key][m])
            if v.size:
                frac = np.arange(1, v.size + 1) / v.size
                ax.step(v, frac, where="post", color=color, label=f"{name} ({v.size} runs)")
                if name == "fault":
                    ax.plot(v, frac, marker, color=color, ms=5)
                within = float(np.mean(v <= limit)) * 100
                ax.annotate(f"{within:.0f} % <= {limit:g} {unit}", (0.02, 0.92 if name == "no fault" else 0.84),
                            xycoords="axes fraction", color=color, fontsize=9)
        ax.axvline(limit, color="k", ls="--", lw=1, label=f"{limit:g} {unit}")
        ax.set_xscale("log")
        ax.set_xlabel(f"{what} [{unit}]")
        ax.set_ylabel("fraction of runs (ECDF)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8, loc="lower right")
    ax = axes[2]
    for name, m, color, marker in groups:
        ax.plot(c["error_tf_m"][m], c["peak_N"][m], marker, color=color, ms=4, alpha=0.7, ls="none",
                label=f"{name}", mfc="none" if marker == "o" else None)
    ax.axvline(CAPTURE_TOLERANCE_M, color="k", ls="--", lw=1)
    ax.axhline(TENSION_LIMIT_N, color="k", ls="--", lw=1)
    both = counts["all"]["captured_and_within_limit"]
    ax.annotate(f"captured and <= {TENSION_LIMIT_N:g} N: {both} of {counts['all']['runs']}", (0.02, 0.95),
                xycoords="axes fraction", fontsize=9, va="top")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("C's error at t_f [m]")
    ax.set_ylabel("peak tension max(T_C, T_P) [N]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    a = counts["all"]
    fig.suptitle(f"campaign {source}: {a['runs']} runs, {a['captured']} captured (<= 0.5 m at t_f and t_f + 20 s), "
                 f"{a['peak_within_limit']} within {TENSION_LIMIT_N:g} N, {a['failed']} failed", fontsize=10)
    return _save(fig, path)


# --------------------------------------------------------------------------------------------- command line
def make(out: Path, which=FIGURES, beads: int = 20, tf_s: float = 230.0, campaign: Path | dict = DEFAULT_CAMPAIGN,
         progress=lambda msg: None) -> dict:
    """Write the figures `which` into `out`; returns {figure: path} and the numbers shown ("numbers").
    `campaign`: the rows' file, or read_campaign's columns."""
    out.mkdir(parents=True, exist_ok=True)
    files, numbers = {}, {}
    if "campaign" in which:
        c = campaign if isinstance(campaign, dict) else read_campaign(campaign)
        files["campaign"] = campaign_figure(c, out / "campaign_miss.png", c["source"])
        numbers["campaign"] = campaign_counts(c)
    if "shape" in which or "tensions" in which:
        specs = flight_specs(beads, tf_s)
        flights = {}
        for label in ("tether-aware", "chapter") if "tensions" in which else ("tether-aware",):
            progress(f"flying {label} on beads N = {beads}, t_f = {tf_s:g} s (core loop)")
            flights[label] = fly_recorded(specs[label])
            s, _ = flights[label]
            numbers[label] = {"captured": s["captured"], "capture": s["capture"],
                              "final_error_C_m": s["final_error_C_m"],
                              "peak_substep_tension_C_N": (s["tether"] or {}).get("peak_substep_tension_C_N"),
                              "peak_substep_tension_P_N": (s["tether"] or {}).get("peak_substep_tension_P_N"),
                              "max_bow_m": (s["tether"] or {}).get("max_bow_m")}
        if "shape" in which:
            s, rec = flights["tether-aware"]
            files["shape"] = shape_figure(rec, s, out / "line_shape.png",
                                          f"tether-aware on beads N = {beads}, t_f = {tf_s:g} s, every "
                                          f"{rec.snapshot_s:g} s")
        if "tensions" in which:
            files["tensions"] = tension_figure(flights, out / "tensions.png", tf_s, beads)
    return {"files": files, "numbers": numbers}


def main(argv=None) -> int:
    from tsr_msgs_py.cli_checks import OneLineParser, number

    from .spec import SpecError

    p = OneLineParser(prog="tsr-approach-figures", description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("docs/figures/approach"), help="directory for the PNGs "
                   "(default docs/figures/approach)")
    p.add_argument("--figures", default=",".join(FIGURES), metavar="LIST",
                   help=f"comma-separated subset of {','.join(FIGURES)} (default: all; shape and tensions fly "
                        "~1 min on the core loop)")
    p.add_argument("--beads", type=number(int, 1, 200), default=20, metavar="N", help="beads of the truth plant (20)")
    p.add_argument("--tf", type=number(float, 1.0, 5000.0), default=230.0, metavar="S", help="t_f of both flights [s]")
    p.add_argument("--campaign", type=Path, default=DEFAULT_CAMPAIGN, metavar="JSONL",
                   help=f"campaign rows (bench/approach_campaign.py --out; default {DEFAULT_CAMPAIGN})")
    p.add_argument("--json", action="store_true", help="print the files and the numbers shown as one JSON object")
    a = p.parse_args(argv)
    which = tuple(w.strip() for w in a.figures.split(",") if w.strip())
    bad = sorted(set(which) - set(FIGURES))
    if bad or not which:
        return _usage(f"--figures {a.figures!r}: not a subset of {','.join(FIGURES)}")
    campaign = a.campaign
    try:
        if "campaign" in which:
            campaign = read_campaign(a.campaign)
    except OSError as exc:
        return _usage(f"--campaign {a.campaign}: cannot read it ({exc.strerror or exc})")
    except (ValueError, UnicodeDecodeError) as exc:
        return _usage(f"--campaign {exc}")
    try:
        flight_specs(a.beads, a.tf)
        a.out.mkdir(parents=True, exist_ok=True)
        probe = a.out / ".tsr-approach-figures-write-test"
        probe.write_text("")
        probe.unlink()
    except SpecError as exc:
        return _usage(str(exc))
    except OSError as exc:
        return _usage(f"--out {a.out}: cannot write there ({exc.strerror or exc})")

    def progress(msg):
        print(f"[tsr-approach-figures] {msg}", file=sys.stderr, flush=True)

    try:
        result = make(a.out, which, a.beads, a.tf, campaign, progress)
    except RuntimeError as exc:  # a planner that fails (the chapter's, or the guidance OCP: GuidanceError)
        print(f"tsr-approach-figures: {' '.join(str(exc).split())}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("tsr-approach-figures: interrupted", file=sys.stderr)
        return 130
    if a.json:
        print(json.dumps(result, default=float))
    else:
        for name, f in result["files"].items():
            print(f"{name}: {f}")
    return 0


def _usage(message: str) -> int:
    print(f"tsr-approach-figures: error: {' '.join(message.split())}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
