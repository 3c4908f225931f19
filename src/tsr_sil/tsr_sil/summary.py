"""`RunSummary`: what a run gives back, built in one place (`build`) for both runners — `tsr_sil.run` (the ROS
graph, from the monitor's streams and the plant's terminal status) and `tsr_sil.fly` (the core loop, from its
arrays and the plant object) — so both have the same keys (`KEYS`) and, for the same streams, the same values.

The metrics are tsr_msgs_py.metrics' (final errors of C and B, tracking errors against the reference, fuel,
saturation); the tether figures are the plant's own running statistics (`PlantReport`: minimum tension at C,
slack periods; the beads plant's run extremes), the same numbers the plant node reports on its status.
A key that does not apply to a run is None (the ROS runner's stream counts in a core-loop run, say).
"""
from __future__ import annotations

import bisect
import dataclasses
import math

import numpy as np

KEYS = (
    # outcome
    "status", "reason", "diverged", "completed", "captured", "capture_tolerance_m",
    # what was flown
    "scenario", "deviation", "approach", "plan_model", "plant_model", "controller", "gain_schedule", "rate_hz",
    "plant_param", "plan", "tf_s", "spec",
    # how
    "runner", "processes", "bag",
    # metrics (tsr_msgs_py.metrics.summary)
    "sim_time_s", "steps", "final_state", "final_error_C_m", "final_error_B_m", "fuel", "saturation_percent",
    "max_error_l", "rms_error_l", "final_error_l", "max_error_theta", "rms_error_theta", "final_error_theta",
    "max_error_phi", "rms_error_phi", "final_error_phi", "plan_fuel", "final_error_C_to_plan_end_m",
    "max_position_error_C_m", "settling_time_s",
    # tether (the plant's statistics)
    "min_tether_tension_N", "slack_percent", "tether",
    # inputs and streams
    "controller_clipped_percent", "modes", "dropped_commands", "lockstep_timeouts", "rejected_commands",
    "stream", "metrics_from",
    # replanning (None without)
    "replanning", "replan_count", "replan_solve_time_s", "replan_failures", "late_replans",
    # an approach with its own guidance (None for the chapter's): C's error at its t_f and at the end
    "capture",
    # time
    "wall_s", "plan_wall_s", "real_time_factor", "steps_per_s",
)
_METRIC_KEYS = ("sim_time_s", "steps", "final_state", "final_error_C_m", "final_error_B_m", "fuel",
                "saturation_percent", "max_error_l", "rms_error_l", "final_error_l", "max_error_theta",
                "rms_error_theta", "final_error_theta", "max_error_phi", "rms_error_phi", "final_error_phi",
                "plan_fuel", "final_error_C_to_plan_end_m", "max_position_error_C_m", "settling_time_s")


class RunSummary(dict):
    """A run's summary: a dict with exactly the keys of `KEYS` (see the module doc)."""


@dataclasses.dataclass
class PlantReport:
    """The plant's running statistics at the end of a run (tsr_plant.plant_core.Plant)."""

    steps: int
    min_tension_N: float  # minimum tether tension at C over the periods (inf: no step)
    slack_steps: int  # periods with a slack tether
    beads: dict | None = None  # beads plant: run extremes (Plant.tether_stats) and the final chord / paid-out length

    @classmethod
    def of_plant(cls, plant) -> "PlantReport":
        beads = None
        if plant.beads is not None:
            rep = plant.tether_state()
            beads = {**{k: float(v) for k, v in plant.tether_stats.items()},
                     "chord_length_m": float(rep["chord_length_m"]), "paid_out_length_m": float(rep["paid_out_length_m"])}
        return cls(int(plant.k), float(plant.min_tension), int(plant.slack_steps), beads)

    @classmethod
    def of_status(cls, values: dict) -> "PlantReport | None":
        """From the plant node's terminal status values (strings; floats as repr, so exact)."""
        if "min_tether_tension_N" not in values:
            return None
        beads = None
        if "run_max_bow_m" in values:
            beads = {k[4:]: float(v) for k, v in values.items() if k.startswith("run_")}
            beads.update(chord_length_m=float(values["chord_length_m"]),
                         paid_out_length_m=float(values["paid_out_length_m"]))
        return cls(int(float(values["steps"])), float(values["min_tether_tension_N"]),
                   int(float(values["slack_steps"])), beads)


def _tether(report: PlantReport | None) -> dict:
    if report is None:
        return {"min_tether_tension_N": None, "slack_percent": None, "tether": None}
    slack = 100.0 * report.slack_steps / max(1, report.steps)
    out = {"min_tether_tension_N": report.min_tension_N if math.isfinite(report.min_tension_N) else None,
           "slack_percent": slack, "tether": None}
    b = report.beads
    if b is not None:
        out["tether"] = {
            "min_tension_C_N": b["min_tension_C_N"], "max_tension_C_N": b["max_tension_C_N"],
            "min_tension_P_N": b["min_tension_P_N"], "max_tension_P_N": b["max_tension_P_N"],
            "slack_percent": slack, "max_bow_m": b["max_bow_m"], "max_bow_time_s": b["max_bow_time_s"],
            "max_bow_chord_m": b["max_bow_chord_m"], "final_chord_PC_m": b["chord_length_m"],
            "final_paid_out_m": b["paid_out_length_m"],
            "peak_substep_tension_C_N": b.get("max_substep_tension_C_N"),
            "peak_substep_tension_P_N": b.get("max_substep_tension_P_N")}
        out["min_tether_tension_N"] = b["min_tension_C_N"]
    return out


def build(spec, *, runner: str, t, x, applied, reference, status: str, reason: str = "",
          plant: PlantReport | None = None, plan_info: dict | None = None, tf_s: float | None = None,
          wall_s: float = math.nan, d: float | None = None, **extra) -> RunSummary:
    """The summary of a run of `spec`: t (N+1,) state times, x (N+1, 6) true states, applied (N, 4) the inputs
    applied over [t_k, t_k+1), `reference` the trajectory tracked (or a PiecewiseReference); `extra` sets any
    other key of KEYS (the runner's counts); d: the C-B distance of the metrics (default: the spec's plant's).
    Keys not given are None."""
    from tsr_msgs_py import metrics

    out = RunSummary.fromkeys(KEYS)
    t, x, applied = np.asarray(t, float), np.asarray(x, float).reshape(-1, 6), np.asarray(applied, float).reshape(-1, 4)
    n = min(max(0, t.size - 1), applied.shape[0])
    if t.size:
        m = metrics.summary(t, x, applied[:n], spec.physical_d_m if d is None else float(d), reference)
        out.update({k: m.get(k) for k in _METRIC_KEYS})
    out["steps"] = n
    out.update(_tether(plant))
    out.update(status=status, reason=reason, diverged="", runner=runner, approach=spec.approach,
               scenario=spec.scenario, deviation=bool(spec.deviation), plan_model=str((plan_info or {}).get(
                   "model", spec.plan_model)), plant_model=spec.plant_model, controller=spec.controller,
               gain_schedule=spec.schedule, rate_hz=float(spec.rate_hz), plant_param=dict(spec.plant_values()),
               plan=dict(plan_info or {}), tf_s=tf_s, spec=spec.to_dict(), wall_s=wall_s)
    sim = float(t[-1] - t[0]) if t.size else 0.0
    out["real_time_factor"] = sim / wall_s if wall_s and wall_s > 0 else None
    out["steps_per_s"] = n / wall_s if wall_s and wall_s > 0 else None
    unknown = sorted(set(extra) - set(KEYS))
    if unknown:
        raise KeyError(f"not summary keys: {unknown}")
    out.update(extra)
    # completed: the plant reached its end with complete streams; captured: and C within the spec's tolerance
    out["completed"] = bool(status == "ok" and not out["diverged"] and t.size > 0)
    err = out["final_error_C_m"]
    out["capture_tolerance_m"] = float(spec.capture_tolerance_m)
    out["captured"] = bool(out["completed"] and err is not None and math.isfinite(err)
                           and err <= spec.capture_tolerance_m)
    cap = out["capture"]
    if cap is not None:  # an approach's capture: within the tolerance at its t_f too (and still at the end)
        e_tf = cap.get("error_C_at_tf_m")
        out["captured"] = bool(out["captured"] and e_tf is not None and math.isfinite(e_tf)
                               and e_tf <= spec.capture_tolerance_m)
    return out


def capture_check(spec, t, x, tf_s: float, d: float | None = None, applied=None) -> dict:
    """C's distance to the capture point at the state nearest tf_s and at the end, and the largest distance over
    [tf_s, end] (the capture hold); from the true states x (N+1, 6) at times t (N+1,); with `applied` (N, 4)
    also the fuel up to tf_s (fuel_to_tf_Ns, integral of |F| over the three thrusters)."""
    from tsr_msgs_py import metrics

    t, x = np.asarray(t, float), np.asarray(x, float).reshape(-1, 6)
    if not t.size:
        return {"tf_s": float(tf_s), "error_C_at_tf_m": None, "error_C_end_m": None, "max_error_C_hold_m": None}
    c, _b = metrics.points_c_b(x, spec.physical_d_m if d is None else float(d))
    err = np.linalg.norm(c - np.asarray(metrics.CAPTURE_POINT_XZ_M, float), axis=1)
    k = int(np.argmin(np.abs(t - tf_s)))
    reached = abs(t[k] - tf_s) <= 1e-6
    out = {"tf_s": float(tf_s), "error_C_at_tf_m": float(err[k]) if reached else None,
           "error_C_end_m": float(err[-1]),
           "max_error_C_hold_m": float(err[k:].max()) if reached else None, "fuel_to_tf_Ns": None}
    if applied is not None and reached:
        u = np.asarray(applied, float).reshape(-1, 4)[:k]
        out["fuel_to_tf_Ns"] = metrics.fuel(t[:k + 1], u)["total"] if k else 0.0
    return out


class PiecewiseReference:
    """The reference the controller tracked under periodic replanning: at time t the version with the latest
    start <= t (trajectory interface of tsr_msgs_py.metrics: sample(t), t, x, u on absolute time, start_time 0)."""

    start_time = 0.0

    def __init__(self, versions: dict):
        self.starts = sorted(versions)
        self.trajs = [versions[s] for s in self.starts]
        ts, xs, us = [], [], []
        for i, tr in enumerate(self.trajs):
            t_abs = tr.t + tr.start_time
            keep = np.ones(t_abs.size, bool) if i + 1 == len(self.trajs) else t_abs < self.starts[i + 1] * 1e-9
            ts.append(t_abs[keep])
            xs.append(tr.x[keep])
            us.append(tr.u[keep])
        self.t, self.x, self.u = np.concatenate(ts), np.concatenate(xs), np.concatenate(us)

    def sample(self, t: float):
        i = max(0, bisect.bisect_right(self.starts, int(round(t * 1e9))) - 1)
        tr = self.trajs[i]
        return tr.sample(t - tr.start_time)


def reference_of(versions: dict, trajectory):
    """The trajectory, or the piecewise reference of several versions (start stamp [ns] -> trajectory)."""
    return trajectory if len(versions) <= 1 else PiecewiseReference(versions)


def format_summary(s: dict) -> str:
    f = s["fuel"]
    verdict = ("captured" if s.get("captured") else "NOT captured") + \
        f" (C within {s['capture_tolerance_m']:g} m of the capture point at t_f)"
    lines = [
        f"run {s.get('status', '?')}: {verdict}",
        f"plan: {s['plan_model']} model, t_f = {s['tf_s']:.1f} s; plant: {s['plant_model']}; "
        f"controller: {s['controller']} ({s['gain_schedule']} gains); deviation: {s['deviation']}",
        f"final error to capture point: C {s['final_error_C_m'] * 1e3:.1f} mm, B {s['final_error_B_m']:.3f} m",
    ]
    cap = s.get("capture")
    if cap:  # an approach with its own guidance: no chapter plan, the capture checked at t_f and at the end
        def mm(v):
            return "n/a" if v is None else f"{v * 1e3:.1f} mm"
        lines[1] = (f"approach: {s['approach']} (own guidance, t_f = {s['tf_s']:.1f} s); plant: {s['plant_model']}; "
                    f"deviation: {s['deviation']}")
        lines[0] = lines[0].replace(" at t_f)", " at t_f and at the end)")
        lines.append(f"C to the capture point: at t_f {mm(cap['error_C_at_tf_m'])}, at the end {mm(cap['error_C_end_m'])}"
                     f", max over the hold {mm(cap['max_error_C_hold_m'])}; fuel to t_f "
                     + ("n/a" if cap["fuel_to_tf_Ns"] is None else f"{cap['fuel_to_tf_Ns']:.3f} N s"))
    if s.get("max_error_l") is not None:
        settled = s.get("settling_time_s")
        settled = f"{settled:.1f} s" if isinstance(settled, (int, float)) and math.isfinite(settled) else "never"
        lines.append(f"tracking error max / rms: l {s['max_error_l']:.4f} / {s['rms_error_l']:.4f} m, "
                     f"theta {s['max_error_theta']:.2e} / {s['rms_error_theta']:.2e} rad, "
                     f"phi {s['max_error_phi']:.2e} / {s['rms_error_phi']:.2e} rad; "
                     f"settled (C within 0.05 m) at {settled}")
    lines.append(f"fuel: F_Bx {f['F_Bx']:.3f}, F_Bz {f['F_Bz']:.3f}, F_M {f['F_M']:.3f}, total {f['total']:.3f} N s;"
                 f" J = {f['J']:.4f} N^2 s")
    sat = ", ".join(f"{k} {v:.1f}%" for k, v in s["saturation_percent"].items())
    if s.get("controller_clipped_percent") is not None:
        clipped = ", ".join(f"{k} {v:.1f}%" for k, v in s["controller_clipped_percent"].items())
        lines.append(f"saturation (applied input on a limit): {sat}; clipped by the controller: {clipped}")
    else:
        lines.append(f"saturation (applied input on a limit): {sat}")
    if s.get("lockstep_timeouts") or s.get("rejected_commands"):
        lines.append(f"WARNING: {s['lockstep_timeouts']} lockstep timeouts, {s['rejected_commands']} rejected commands")
    st = s.get("stream") or {}
    ignored = sum(st.get("states_ignored", {}).values()) + sum(st.get("applied_ignored", {}).values())
    if st.get("states_missing") or ignored or st.get("trajectories_rejected"):
        lines.append(f"WARNING: {st.get('states_missing')} states missing; ignored {st.get('states_ignored')} states, "
                     f"{st.get('applied_ignored')} applied commands, {st.get('trajectories_rejected')} trajectories"
                     f" (last: {st.get('last_ignored_reason')})")
    t = s.get("tether") or {}
    if t.get("peak_substep_tension_C_N") is not None:
        lines.append(f"peak line tension over every integrator substep: C {t['peak_substep_tension_C_N']:.3f} N, "
                     f"P {t['peak_substep_tension_P_N']:.3f} N; max bow {t['max_bow_m']:.1f} m")
    if s.get("min_tether_tension_N") is not None:
        lines.append(f"tether tension at C: min {s['min_tether_tension_N']:.4f} N, slack (< 0) "
                     f"{s['slack_percent']:.1f}% of the periods")
    if s.get("diverged"):
        lines.append(f"WARNING: plant {s['diverged']}")
    if s.get("replanning"):
        r = s["replanning"]
        st = r["replan_solve_time_s"]
        times = f"max {st['max']:.3f} s, p95 {st['p95']:.3f} s" if st["max"] is not None else "none"
        lines.append(f"replanning every {r['period_s']:g} s (latency {r['latency_s']:g} s): {r['replan_count']} "
                     f"replans, {r['replan_failures']} failed, {r['late_replans']} late; solve time {times}")
    lines.append(f"wall {s['wall_s']:.2f} s, real-time factor {s['real_time_factor']:.0f}x, "
                 f"{s['steps_per_s']:.0f} steps/s")
    if s.get("bag"):
        lines.append(f"bag: {s['bag']}")
    return "\n".join(lines)
