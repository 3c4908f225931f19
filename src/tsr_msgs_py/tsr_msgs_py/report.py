"""`tsr-report BAG [--out DIR] [--json]`: run metrics and the chapter's figures from a bag alone.

Metrics use tsr_msgs_py.metrics (the definitions of `tsr-sil`'s summary). Inputs taken from the bag:
- states: /tsr/state (views.State), sorted by stamp;
- inputs: /tsr/plant/applied_command (what the plant applied, as tsr-sil uses) when recorded, else
  /tsr/command; held (zero-order) from its stamp to the next state: u_k = last input with stamp <= t_k;
- trajectory: the last /tsr/trajectory (as tsr-sil), sampled at t - start_time.
Figures (PNG, headless matplotlib), after the chapter's Figs. 5.3-5.6:
  fig_5_3_path.png      path of C and B in the orbital x-z plane, planned path of C, capture point
  fig_5_4_controls.png  deploy acceleration, F_Bx, F_Bz, F_M against time, plan and plant limits
  fig_5_5_fuel.png      cumulative fuel integral |F| dt per thruster and total
  fig_5_6_states.png    l, theta, phi against the desired states, and their errors
"""
from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np

from . import metrics
from . import topics as T
from .bag import BagError, BagReader, decode, info
from .cli_checks import OneLineParser, UsageError, check_bag, check_out_dir, fail, number

DEFAULT_D_M = 0.3  # C to robot centre B [m] (model.Params default)
THRUSTER_NAMES = metrics.THRUSTERS  # ("F_Bx", "F_Bz", "F_M")
INPUT_LABELS = ("deploy acceleration $\\ddot l_0$ [m/s$^2$]", "$F_{Bx}$ [N]", "$F_{Bz}$ [N]", "$F_M$ [N]")
FIGURES = ("fig_5_3_path.png", "fig_5_4_controls.png", "fig_5_5_fuel.png", "fig_5_6_states.png")
TETHER_FIGURE = "fig_tether.png"  # when the bag has the deployer's state (tension at P, paid-out vs |PC|)


# --- pure functions on arrays (reusable by tsr-sil) --------------------------------------------
def hold_inputs(t: np.ndarray, t_u: np.ndarray, u: np.ndarray, fill: float = 0.0) -> np.ndarray:
    """Zero-order hold: for each time t_k the last input with stamp <= t_k, (N, 4); `fill` before the first."""
    t, t_u, u = np.asarray(t, float), np.asarray(t_u, float), np.asarray(u, float).reshape(-1, 4)
    out = np.full((t.size, 4), float(fill))
    if t_u.size == 0:
        return out
    order = np.argsort(t_u, kind="stable")
    t_u, u = t_u[order], u[order]
    idx = np.searchsorted(t_u, t + 1e-12, side="right") - 1  # 1e-12: equal stamps after float rounding
    ok = idx >= 0
    out[ok] = u[idx[ok]]
    return out


def desired_states(t: np.ndarray, trajectory) -> np.ndarray:
    """x*(t) (N, 6) of a views.Trajectory sampled at t - trajectory.start_time."""
    return np.array([trajectory.sample(float(tk) - trajectory.start_time)[0] for tk in np.asarray(t, float)])


def cumulative_fuel(t: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Running integral of |F| per thruster (N, 3) [N s], u[k] held over [t_k, t_k+1); starts at 0."""
    t, u = np.asarray(t, float), np.asarray(u, float)
    dt = np.diff(t)
    inc = np.abs(u[: dt.size, 1:4]) * dt[:, None]
    return np.vstack([np.zeros((1, 3)), np.cumsum(inc, axis=0)])


def run_metrics(t, x, u, trajectory=None, d: float = DEFAULT_D_M, capture_xz=metrics.CAPTURE_POINT_XZ_M) -> dict:
    """Final distances of C and B to the capture point, max/RMS tracking errors of l, theta, phi, fuel per
    thruster and total, J = integral (sum F^2)/2 dt, saturation [%] vs plant limits: metrics.summary."""
    return metrics.summary(t, x, u, d, trajectory, capture_xz)


# --- from a bag --------------------------------------------------------------------------------
@dataclasses.dataclass
class Run:
    t: np.ndarray  # state times [s] (N,)
    x: np.ndarray  # states (N, 6)
    t_u: np.ndarray  # input stamps [s] (M,)
    u_raw: np.ndarray  # inputs (M, 4) as recorded
    u: np.ndarray  # inputs held at the state times (N, 4)
    input_topic: str
    trajectory: object | None
    counts: dict
    truncated: bool
    invalid: dict = dataclasses.field(default_factory=dict)  # topic -> messages skipped (undecodable / invalid)
    first_invalid: dict = dataclasses.field(default_factory=dict)  # topic -> why the first one was skipped
    state_topic: str = T.STATE  # the truth when the bag has it (then /tsr/state is a measurement)
    tether_shapes: list = dataclasses.field(default_factory=list)  # (t, (M, 2) x, z of P, beads..., C)
    deployer: np.ndarray | None = None  # (K, 4): t, paid-out length [m], its rate [m/s], tension at the reel [N]


def load_run(path, input_topic: str | None = None) -> Run:
    """States, inputs and the (last) trajectory of a bag; raises BagError if it has no states."""
    from .views import Command, State, Trajectory, ValidationError

    reader = BagReader(path)
    applied = getattr(T, "APPLIED_COMMAND", None)
    states: list = []
    inputs: dict[str, list] = {T.COMMAND: [], **({applied: []} if applied else {})}
    traj = None
    counts: dict[str, int] = {}
    truth_topic = getattr(T, "TRUTH_STATE", None)
    deployer_topic = getattr(T, "DEPLOYER_STATE", None)
    truths: list = []
    shapes: list = []
    deployer: list = []
    wanted = [T.STATE, T.TRAJECTORY, *inputs, *[x for x in (truth_topic, deployer_topic, T.TETHER_MARKER) if x]]
    invalid: dict[str, int] = {}
    first_invalid: dict[str, str] = {}
    for m in reader.messages(wanted):
        counts[m.topic] = counts.get(m.topic, 0) + 1
        try:
            msg = decode(m)
            if m.topic == T.STATE:
                s = State.from_msg(msg)
                states.append(np.concatenate([[s.t], s.x]))
            elif m.topic == truth_topic:
                s = State.from_msg(msg)
                truths.append(np.concatenate([[s.t], s.x]))
            elif m.topic == deployer_topic:
                vals = [msg.position[0], msg.velocity[0], msg.effort[0]]
                if not all(math.isfinite(v) for v in vals):
                    raise ValueError(f"deployer state not finite: {vals}")
                deployer.append([msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9, *vals])
            elif m.topic == T.TETHER_MARKER:
                pts = np.array([[p.x, p.z] for p in msg.points])
                if len(pts) >= 3:  # P, ..., C, B: keep the line P ... C
                    shapes.append((msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9, pts[:-1]))
            elif m.topic == T.TRAJECTORY:
                traj = Trajectory.from_msg(msg)
            else:
                c = Command.from_msg(msg)
                inputs[m.topic].append(np.concatenate([[c.t], c.u]))
        except BagError:
            raise  # a type not installed here: nothing of the bag could be read
        except Exception as exc:  # ValidationError, or CDR that does not deserialize: skip it and count it
            invalid[m.topic] = invalid.get(m.topic, 0) + 1
            if m.topic not in first_invalid:
                why = exc if isinstance(exc, ValidationError) else f"{type(exc).__name__}: {exc}"
                first_invalid[m.topic] = f"log time {m.log_time_ns} ns: {' '.join(str(why).split())}"
    state_topic = T.STATE
    if len(truths) >= 2:
        states, state_topic = truths, truth_topic
    if len(states) < 2:
        raise BagError(f"{path}: needs at least 2 messages on {T.STATE}, found {len(states)}")
    if input_topic is None:
        input_topic = applied if applied and inputs[applied] else T.COMMAND
    elif input_topic not in inputs:
        raise BagError(f"input topic must be one of {sorted(inputs)}, got {input_topic}")
    st = np.array(sorted(states, key=lambda r: r[0]))
    ins = np.array(sorted(inputs[input_topic], key=lambda r: r[0])).reshape(-1, 5)
    u = hold_inputs(st[:, 0], ins[:, 0], ins[:, 1:])
    dep = np.array(sorted(deployer)) if deployer else None
    return Run(st[:, 0], st[:, 1:], ins[:, 0], ins[:, 1:], u, input_topic, traj, counts, reader.truncated, invalid,
               first_invalid, state_topic, sorted(shapes, key=lambda s: s[0]), dep)


def report(path, d: float = DEFAULT_D_M, input_topic: str | None = None) -> tuple[dict, Run]:
    run = load_run(path, input_topic)
    out = run_metrics(run.t, run.x, run.u, run.trajectory, d)
    out.update({"bag": str(path), "input_topic": run.input_topic, "input_count": int(run.t_u.size),
                "state_count": int(run.t.size), "has_trajectory": run.trajectory is not None,
                "bag_truncated": run.truncated, "d_m": d,
                "skipped_messages": dict(sorted(run.invalid.items())),  # invalid / undecodable, per topic
                "skipped_messages_total": int(sum(run.invalid.values())),
                "skipped_first_reason": dict(sorted(run.first_invalid.items())),
                "recorder_lost_total": _recorder_lost(path),
                "limits": {"deploy_accel_mps2": [float(metrics.PLANT_LOWER[0]), float(metrics.PLANT_UPPER[0])],
                           "thrust_max_N": float(metrics.PLANT_UPPER[1])}})
    return out, run


def _recorder_lost(path) -> int | None:
    """The recorder's estimate of messages lost while recording (metadata "tsr_recorder"), None if not recorded."""
    rec = info(path).get("recorder")
    return None if rec is None else int(rec["lost_total"])


def to_json(summary: dict, **kwargs) -> str:
    """Strict JSON (no NaN: a run that never settles gives "settling_time_s": null)."""
    return metrics.dumps(summary, **kwargs)


# --- figures -----------------------------------------------------------------------------------
def make_figures(run: Run, out_dir, d: float = DEFAULT_D_M, capture_xz=metrics.CAPTURE_POINT_XZ_M) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    t, x, u = run.t, run.x, run.u
    ref = desired_states(t, run.trajectory) if run.trajectory is not None else None
    paths = []

    def save(fig, name):
        fig.tight_layout()
        p = out_dir / name
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)

    # Fig. 5.3: path in the orbital x-z plane
    c, b = metrics.points_c_b(x, d)
    fig, ax = plt.subplots(figsize=(6.4, 5.6))
    if ref is not None:
        tr = run.trajectory
        ts = np.linspace(tr.t[0], tr.t[-1], 400)
        xs = np.array([tr.sample(float(tk))[0] for tk in ts])
        cs, _ = metrics.points_c_b(xs, d)
        ax.plot(cs[:, 0], cs[:, 1], "--", color="0.5", lw=1.5, label="planned C")
    ax.plot(c[:, 0], c[:, 1], color="C0", lw=1.8, label="tether end C")
    ax.plot(b[:, 0], b[:, 1], color="C1", lw=1.0, alpha=0.8, label="robot centre B")
    shapes = _snapshots(run.tether_shapes, every_s=20.0)
    for i, (ts_, pts) in enumerate(shapes):  # the real line (beads plant): shape every ~20 s
        ax.plot(pts[:, 0], pts[:, 1], "-", color="0.55", lw=0.8, alpha=0.9,
                label="tether every 20 s" if i == 0 else None)
    ax.plot([0], [0], "ks", ms=6, label="platform P (origin)")
    ax.plot([capture_xz[0]], [capture_xz[1]], "r*", ms=14, label="capture point")
    ax.plot([c[-1, 0]], [c[-1, 1]], "o", color="C0", ms=5)
    # inset: the final approach (only when it ends near the capture point), where d is visible
    cap = np.asarray(capture_xz, dtype=float)
    dist = float(np.linalg.norm(c[-1] - cap))
    if dist <= 50.0:
        mid = 0.5 * (c[-1] + cap)
        span = max(1.5 * dist, 4.0 * d, 1.0)
        ins = ax.inset_axes([0.08, 0.08, 0.38, 0.38])
        ins.plot(c[:, 0], c[:, 1], color="C0", lw=1.8)
        ins.plot(b[:, 0], b[:, 1], color="C1", lw=1.0)
        if ref is not None:
            ins.plot(cs[:, 0], cs[:, 1], "--", color="0.5", lw=1.2)
        ins.plot([cap[0]], [cap[1]], "r*", ms=12)
        ins.set_xlim(mid[0] - span, mid[0] + span)
        ins.set_ylim(mid[1] - span, mid[1] + span)
        ins.set_aspect("equal")
        ins.tick_params(labelsize=7)
        ins.ticklabel_format(useOffset=False)
        ins.set_title(f"final approach, C {dist:.3g} m from capture", fontsize=8)
        ins.grid(True, alpha=0.3)
    ax.set_xlabel("x, along-track [m]")
    ax.set_ylabel("z, towards Earth [m]")
    ax.set_title("Robot path in the orbital x-z plane")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    save(fig, FIGURES[0])

    # Fig. 5.4: control profiles
    fig, axes = plt.subplots(4, 1, figsize=(7.5, 8.5), sharex=True)
    lo, hi = metrics.PLANT_LOWER, metrics.PLANT_UPPER
    kind = "commanded" if run.input_topic == T.COMMAND else "applied"
    for i, ax in enumerate(axes):
        ax.step(t, u[:, i], where="post", color="C0", lw=1.2, label=f"{kind} ({run.input_topic})")
        if run.trajectory is not None:
            us = np.array([run.trajectory.sample(float(tk) - run.trajectory.start_time)[1] for tk in t])
            ax.plot(t, us[:, i], "--", color="0.4", lw=1.0, label="planned u*")
        for lim in (lo[i], hi[i]):
            ax.axhline(lim, color="r", ls=":", lw=1.0)
        ax.set_ylabel(INPUT_LABELS[i], fontsize=9)
        ax.grid(True, alpha=0.3)
    axes[0].plot([], [], "r:", label="plant limits")
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("time t [s]")
    axes[0].set_title("Control profiles")
    save(fig, FIGURES[1])

    # Fig. 5.5: cumulative fuel
    cf = cumulative_fuel(t, u)
    fig, ax = plt.subplots(figsize=(7.0, 4.5))
    for i, name in enumerate(THRUSTER_NAMES):
        ax.plot(t, cf[:, i], lw=1.5, label=f"{name}: {cf[-1, i]:.3g} N s")
    ax.plot(t, cf.sum(axis=1), "k--", lw=1.2, label=f"total: {cf[-1].sum():.3g} N s")
    ax.set_xlabel("time t [s]")
    ax.set_ylabel(r"cumulative fuel $\int |F|\,dt$ [N s]")
    ax.set_title("Fuel per thruster")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)
    save(fig, FIGURES[2])

    # Fig. 5.6: states vs desired, errors
    fig, axes = plt.subplots(3, 2, figsize=(10, 8), sharex=True)
    spec = ((0, "tether length l", "[m]", 1.0), (2, r"tether angle $\theta$", "[deg]", 180 / math.pi),
            (4, r"attitude $\varphi$", "[deg]", 180 / math.pi))
    for row, (i, name, unit, k) in enumerate(spec):
        ax = axes[row, 0]
        ax.plot(t, k * x[:, i], color="C0", lw=1.5, label="actual")
        if ref is not None:
            ax.plot(t, k * ref[:, i], "--", color="0.3", lw=1.2, label="desired")
        ax.set_ylabel(f"{name} {unit}")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
        ax = axes[row, 1]
        if ref is not None:
            err = k * (x[:, i] - ref[:, i])
            ax.plot(t, err, color="C3", lw=1.2)
            ax.axhline(0.0, color="0.5", lw=0.8)
            m = float(np.max(np.abs(err))) * 1.25 or 1e-9
            ax.set_ylim(-m, m)  # symmetric about zero, no offset notation
            ax.ticklabel_format(axis="y", useOffset=False)
        else:
            ax.text(0.5, 0.5, "no trajectory in bag", ha="center", va="center", transform=ax.transAxes)
        ax.set_ylabel(f"error {unit}")
        ax.grid(True, alpha=0.3)
    axes[0, 0].set_title("States and desired states")
    axes[0, 1].set_title("Tracking errors (actual - desired)")
    axes[-1, 0].set_xlabel("time t [s]")
    axes[-1, 1].set_xlabel("time t [s]")
    save(fig, FIGURES[3])

    if run.deployer is not None and len(run.deployer) > 1:  # tension at the reel, paid-out vs |PC|
        dep = run.deployer
        fig, axes = plt.subplots(2, 1, figsize=(7.5, 6.0), sharex=True)
        axes[0].plot(dep[:, 0], dep[:, 3], color="C2", lw=1.0, label="tension at the reel P")
        axes[0].axhline(0.0, color="0.5", lw=0.8)
        axes[0].set_ylabel("tension [N]")
        axes[0].set_title("Tether tension and length")
        axes[0].legend(loc="best", fontsize=8)
        axes[0].grid(True, alpha=0.3)
        axes[1].plot(dep[:, 0], dep[:, 1], color="C0", lw=1.2, label="paid out l0 (deployer)")
        axes[1].plot(t, x[:, 0], "--", color="C1", lw=1.2, label="|PC| (what the range sensor sees)")
        axes[1].set_ylabel("length [m]")
        axes[1].set_xlabel("time t [s]")
        axes[1].legend(loc="best", fontsize=8)
        axes[1].grid(True, alpha=0.3)
        save(fig, TETHER_FIGURE)
    return paths


def _snapshots(shapes: list, every_s: float) -> list:
    """One tether shape per `every_s` of simulated time (the first at or after each multiple), and the last."""
    out, next_t = [], 0.0
    for t, pts in shapes:
        if t >= next_t and len(pts) > 2:
            out.append((t, pts))
            next_t = (math.floor(t / every_s) + 1) * every_s
    if shapes and len(shapes[-1][1]) > 2 and (not out or out[-1][0] != shapes[-1][0]):
        out.append(shapes[-1])
    return out


def format_summary(s: dict) -> str:
    f = s["fuel"]
    lines = [f"bag: {s['bag']} ({s['state_count']} states, {s['input_count']} inputs from {s['input_topic']})",
             f"sim time: {s['sim_time_s']:.3f} s over {s['steps']} steps",
             f"final distance to capture point: C {s['final_error_C_m']:.4g} m, B {s['final_error_B_m']:.4g} m"]
    if s["has_trajectory"]:
        lines.append("tracking errors (max / RMS): " + ", ".join(
            f"{n} {s[f'max_error_{n}']:.3g} / {s[f'rms_error_{n}']:.3g} {'m' if n == 'l' else 'rad'}"
            for n in ("l", "theta", "phi")))
    lines.append("fuel [N s]: " + ", ".join(f"{n} {f[n]:.4g}" for n in THRUSTER_NAMES)
                 + f", total {f['total']:.4g}; J = {f['J']:.4g} N^2 s")
    lines.append("saturation [% of steps]: " + ", ".join(f"{k} {v:.1f}" for k, v in s["saturation_percent"].items()))
    if s.get("skipped_messages_total"):
        lines.append(f"WARNING: skipped {s['skipped_messages_total']} invalid messages: " + "; ".join(
            f"{t} {n} (first at {s['skipped_first_reason'].get(t, '?')})" for t, n in s["skipped_messages"].items()))
    if s.get("recorder_lost_total"):
        lines.append(f"WARNING: the recorder lost about {s['recorder_lost_total']} messages (tsr-bag info for details)")
    if s.get("figures"):
        lines.append("figures: " + ", ".join(s["figures"]))
    return "\n".join(lines)


def main(argv=None) -> int:
    p = OneLineParser(prog="tsr-report", description="Metrics and the chapter's figures from a TSR bag.")
    p.add_argument("bag")
    p.add_argument("--out", "-o", default=None, help="directory for summary.json and figures (default: BAG_report/)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--d", type=number(float, lo=0.0, lo_open=True, what=" [m]"), default=DEFAULT_D_M,
                   help="distance C to robot centre B [m]")
    p.add_argument("--input-topic", default=None, choices=[T.APPLIED_COMMAND, T.COMMAND],
                   help="inputs to integrate (default: applied command if recorded)")
    p.add_argument("--no-figures", action="store_true")
    args = p.parse_args(argv)
    try:  # every input checked before any work
        bag_path = check_bag(args.bag)
        out_dir = check_out_dir(Path(args.out) if args.out else bag_path.with_name(bag_path.stem + "_report"))
    except UsageError as exc:
        return fail(p.prog, exc)
    try:
        summary, run = report(bag_path, args.d, args.input_topic)
    except BagError as exc:  # e.g. no states: the bag is not a TSR run
        return fail(p.prog, exc)
    if not args.no_figures:
        summary["figures"] = [str(pth) for pth in make_figures(run, out_dir, args.d)]
    out_dir.mkdir(parents=True, exist_ok=True)
    text = to_json(summary, indent=2)
    (out_dir / "summary.json").write_text(text + "\n")
    print(text if args.json else format_summary(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
