"""The figure and the table of docs/replanning.md from bench/replanning_results.py's output (results.jsonl + bags).

  .venv/bin/python bench/replanning_figure.py --out build/replanning --png docs/figures/replanning.png
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np


def load_bag(path):
    from tsr_msgs_py import topics
    from tsr_msgs_py.bag import BagReader, decode
    from tsr_msgs_py.views import Command, State, Trajectory, stamp_to_nanoseconds

    states, applied, versions = [], [], {}
    for m in BagReader(path).messages([topics.STATE, topics.APPLIED_COMMAND, topics.TRAJECTORY]):
        msg = decode(m)
        if m.topic == topics.STATE:
            s = State.from_msg(msg)
            states.append((s.t, *s.x))
        elif m.topic == topics.APPLIED_COMMAND:
            c = Command.from_msg(msg)
            applied.append((c.t, *c.u))
        else:
            versions[stamp_to_nanoseconds(msg.header.stamp)] = Trajectory.from_msg(msg)
    return np.array(sorted(states)), np.array(sorted(applied)), versions


def reference(versions, t):
    starts = sorted(versions)
    out = []
    for tk in t:
        s = max([s for s in starts if s <= round(tk * 1e9)] or [starts[0]])
        v = versions[s]
        out.append(v.sample(tk - v.start_time)[0])
    return np.array(out)


def table(rows) -> str:
    head = ("| case | mode | final error C [mm] | fuel ∫\\|F\\| [N s] | J [N² s] | slack % | saturation % l̈₀ / F (max) | "
            "replans (failed, late) | solve time max / P95 [s] |")
    lines = [head, "|" + "---|" * 9]
    for r in rows:
        sat = r["saturation_percent"] or {}
        rep = "–" if r["replan_count"] is None else f"{r['replan_count']} ({r['replan_failures']}, {r['late_replans']})"
        st = "–" if r["solve_max_s"] is None else f"{r['solve_max_s']:.2f} / {r['solve_p95_s']:.2f}"
        lines.append(f"| {r['case']} | {r['mode']} | {r['final_error_C_m'] * 1e3:.3f} | {r['fuel_Ns']:.3f} | "
                     f"{r['J']:.3f} | {r['slack_percent']:.1f} | {sat.get('l_ddot0', math.nan):.1f} / {max(sat.get(k, 0.0) for k in ('F_Bx', 'F_Bz', 'F_M')):.1f} | {rep} | {st} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p = argparse.ArgumentParser()
    p.add_argument("--out", type=Path, default=Path("build/replanning"))
    p.add_argument("--png", type=Path, default=Path("docs/figures/replanning.png"))
    p.add_argument("--case", default="mu+20%, m_B+20%")
    args = p.parse_args(argv)
    rows = {}
    for line in (args.out / "results.jsonl").read_text().splitlines():
        r = json.loads(line)
        if r.get("status") == "success":
            rows[(r["case"], r["mode"])] = r
    order = ["PD only", "replan 30 s", "replan 10 s", "replan 10 s, L = 1 s"]
    cases = list(dict.fromkeys(c for c, _ in rows))
    print(table([rows[(c, m)] for c in cases for m in order if (c, m) in rows]))
    modes = [m for m in ("PD only", "replan 30 s", "replan 10 s") if (args.case, m) in rows]
    fig, ax = plt.subplots(2, 2, figsize=(11, 7.5))
    for mode in modes:
        states, applied, versions = load_bag(rows[(args.case, mode)]["bag"])
        t, x = states[:, 0], states[:, 1:]
        n = min(len(applied), len(t) - 1)
        dt = np.diff(t[: n + 1])
        fuel = np.concatenate([[0.0], np.cumsum(np.sum(np.abs(applied[:n, 2:5]), axis=1) * dt)])
        ax[0, 0].plot(t[: n + 1], fuel, label=mode)
        ref = reference(versions, t)
        ax[0, 1].plot(t, np.degrees(x[:, 2] - ref[:, 2]), label=mode)
        c = np.column_stack([x[:, 0] * np.cos(x[:, 2]), -x[:, 0] * np.sin(x[:, 2])])
        dist = np.linalg.norm(c - np.array([1000.0, -1000.0]), axis=1)
        sel = t >= t[-1] - 40
        ax[1, 0].semilogy(t[sel], np.maximum(dist[sel], 1e-6), label=mode)
        starts = sorted(versions)[1:]
        ax[0, 1].plot([s * 1e-9 for s in starts if s > 0], [0.0] * len([s for s in starts if s > 0]), "|",
                      ms=8, color=ax[0, 1].lines[-1].get_color())
    ax[0, 0].set(xlabel="t [s]", ylabel="∫ |F| dt [N s]", title=f"fuel ({args.case} plant)")
    ax[0, 1].set(xlabel="t [s]", ylabel="θ − θ* (active version) [deg]", title="θ tracking error (ticks: replans)")
    ax[1, 0].set(xlabel="t [s]", ylabel="|C − capture point| [m]", title="final approach")
    cases = sorted({c for c, _ in rows}, key=lambda c: list(dict.fromkeys(c for c, _ in rows)).index(c))
    all_modes = ["PD only", "replan 30 s", "replan 10 s", "replan 10 s, L = 1 s"]
    w = 0.8 / len(all_modes)
    for i, mode in enumerate(all_modes):
        vals = [rows[(c, mode)]["final_error_C_m"] * 1e3 if (c, mode) in rows else np.nan for c in cases]
        ax[1, 1].bar(np.arange(len(cases)) + (i - 1.5) * w, vals, w, label=mode)
    ax[1, 1].set_xticks(np.arange(len(cases)), cases)
    ax[1, 1].set(ylabel="final error of C [mm]", title="final error by plant", yscale="log")
    for a in ax.flat:
        a.grid(True, alpha=0.3)
        a.legend(fontsize=8)
    fig.tight_layout()
    args.png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.png, dpi=110)
    print(f"wrote {args.png}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
