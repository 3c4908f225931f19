"""When and where a campaign run's peak line tension occurs: per-period records of one truth-campaign draw.

  PYTHONPATH=src/tsr_plant:src/tsr_planner:src/tsr_controller:src/tsr_msgs_py:src/tsr_sil \\
      .venv/bin/python bench/approach_snap_diagnose.py src/tsr_sil/config/truth_dispersions.yaml --ids 4,17 \\
      [--approach tether-aware-first-sample] [--dump-dir build/snaps]

The run is flown exactly as bench/approach_campaign.py flies it (same draw, same RunSpec); the plant is read here
for the record only, never by the controller. Per period: the substep peak tension at C, at P and anywhere in
the line, the smallest segment tension (slack), the true and estimated line force at C, the reel's command and
the planned tension, thrust. Per run (one JSON line): the time and place of the peak, its phase (early braking
end t < 20 s, flight, hold after t_f, in a thruster fault), the share of the 10 s before it with C slack, and
the peak's first period above 2 N.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))


def diagnose(path: str, run_id: int, approach: str, dump_dir: Path | None = None) -> dict:
    import tsr_sil
    from tsr_sil import approaches, core_loop
    from tsr_sil.campaign_dispersions import sample_run
    from tsr_sil.campaign_runs import load_campaign, run_spec

    c = load_campaign(path)
    seed, values = sample_run(c, run_id)
    rec: list = []
    plant_box: list = []
    inner_factory = approaches.APPROACHES[approach]

    def factory(spec, trajectory, **kw):
        ctrl = inner_factory(spec, trajectory, **kw)
        ctrl.needs_load_cell = True  # the loop then calls load_cell_C(plant): the plant is kept for the record
        inner = ctrl.command

        def command(t_ns, inputs):
            u = inner(t_ns, inputs)
            plant = plant_box[-1]
            b = plant.beads
            est = ctrl.estimated.last_estimate if ctrl.estimated is not None else None
            ref = ctrl.approach.last_reference
            f_true = inputs.line_force_C
            f_est = est.force_C if est is not None else (np.nan, np.nan)
            rec.append((t_ns * 1e-9, float(b.tension_max[-1]), float(b.tension_max[0]), float(b.tension_max.max()),
                        float(b.tension_min.min()), float(np.hypot(*f_true)), float(np.hypot(*f_est)),
                        float(u[0]), float(u[1]), float(u[2]), float(u[3]),
                        ref.tension_P if ref is not None else np.nan, inputs.deployer.tension_P, inputs.deployer.l0,
                        inputs.deployer.l0_dot, float(np.hypot(*plant.beads.r_c)) if hasattr(b, "r_c") else np.nan))
            return u
        ctrl.command = command
        return ctrl
    factory.uses_plan = False
    name = "snap-diagnose"
    approaches.register(name, factory)
    real_load_cell = core_loop.load_cell_C

    def load_cell_keep(plant):
        if not plant_box or plant_box[-1] is not plant:
            plant_box.append(plant)
        return real_load_cell(plant)
    core_loop.load_cell_C = load_cell_keep
    try:
        spec = dataclasses.replace(run_spec(c, values, seed), approach=name)
        s = tsr_sil.fly(spec)
    finally:
        core_loop.load_cell_C = real_load_cell
        approaches.APPROACHES.pop(name)
    r = np.array(rec)
    cols = ("t", "Tmax_C", "Tmax_P", "Tmax_line", "Tmin_line", "fC_true", "fC_est", "l0dd", "FBx", "FBz", "FM",
            "T_plan", "T_P_meas", "l0", "l0_dot", "chord")
    if dump_dir is not None:
        dump_dir.mkdir(parents=True, exist_ok=True)
        np.savez(dump_dir / f"run{run_id}_{approach}.npz", **{k: r[:, i] for i, k in enumerate(cols)})
    t = r[:, 0]
    k = int(np.argmax(r[:, 3]))
    where = "C" if r[k, 1] >= 0.99 * r[k, 3] else ("P" if r[k, 2] >= 0.99 * r[k, 3] else "inside")
    tf = float(c.tf_s)
    f_start = values.get("fault_start_s")
    f_end = None if f_start is None else f_start + values.get("fault_duration_s", 0.0)
    faulty = values.get("fault_thruster", "none") != "none"
    t_pk = float(t[k])
    if faulty and f_start <= t_pk <= f_end + 10.0:
        phase = f"fault {values['fault_thruster']} ({f_start:.0f}-{f_end:.0f} s)"
    elif t_pk < 20.0:
        phase = "early (braking end)"
    elif t_pk > tf:
        phase = "hold"
    else:
        phase = "flight"
    before = (t >= t_pk - 10.0) & (t < t_pk)
    over = np.flatnonzero(r[:, 3] > 2.0)
    periods_over = int(over.size)
    tops = np.argsort(r[:, 3])[::-1]
    episodes = []  # the separate >2 N episodes (start times), up to 6
    for i in over:
        if not episodes or t[i] - episodes[-1][1] > 5.0:
            episodes.append([float(t[i]), float(t[i]), float(r[i, 3])])
        else:
            episodes[-1][1] = float(t[i])
            episodes[-1][2] = max(episodes[-1][2], float(r[i, 3]))
    cap = s["capture"] or {}
    return {"run_id": run_id, "approach": approach, "captured": s["captured"], "error_tf_m": cap.get("error_C_at_tf_m"),
            "fuel_to_tf_Ns": cap.get("fuel_to_tf_Ns"),
            "peak_N": float(r[k, 3]), "peak_t_s": t_pk, "peak_where": where, "phase": phase,
            "C_slack_share_10s_before": float(np.mean(r[before, 5] < 1e-6)) if before.any() else None,
            "est_force_C_at_peak_N": float(r[k, 6]), "true_force_C_at_peak_N": float(r[k, 5]),
            "reel_l0dd_at_peak": float(r[k, 7]), "planned_T_at_peak_N": float(r[k, 11]),
            "periods_over_2N": periods_over, "episodes_over_2N": [[round(a, 1), round(b, 1), round(m, 2)]
                                                                   for a, b, m in episodes[:6]],
            "episodes_count": len(episodes), "top_periods_t_s": [round(float(t[i]), 1) for i in tops[:5]],
            "release": {q: values.get(q) for q in ("l0", "l_dot0", "theta0", "theta_dot0")},
            "alpha": values.get("alpha"), "EA": values.get("EA"), "fault": values.get("fault_thruster", "none")}


def main(argv=None) -> int:
    from approach_campaign import parse_ids
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("file")
    p.add_argument("--ids", required=True)
    p.add_argument("--approach", default="tether-aware-first-sample")
    p.add_argument("--dump-dir", type=Path, default=None)
    a = p.parse_args(argv)
    try:
        ids = parse_ids(a.ids)
    except ValueError as exc:
        print(f"approach_snap_diagnose: {exc}", file=sys.stderr)
        return 2
    from tsr_sil import approaches
    if a.approach not in approaches.APPROACHES:
        print(f"approach_snap_diagnose: approach {a.approach!r} is not registered", file=sys.stderr)
        return 2
    for i in ids:
        print(json.dumps(diagnose(a.file, i, a.approach, a.dump_dir)), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
