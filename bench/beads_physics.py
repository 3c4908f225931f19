"""Physics of the beads (lumped-mass string) plant on the chapter scenario, pure Python (no ROS).

    .venv/bin/python bench/beads_physics.py [--quick]

Plans (tsr_planner, coupled model, t_f = 230 s): "chapter" (the default minimum-fuel plan, which needs
a pushing tether 12-90 s) and "taut" (the same with the tension floor T_C >= 0.01 N).  Modes: "open"
(u* at mid-period only), "attitude" (u* plus the controller's phi loop, as E1), "closed" (the full
TrackingController as controller_node uses it: x* at the period start, u* at mid-period, the final
state held after t_f).
1. convergence in N (5, 10, 20, 40): taut plan, attitude loop, beads vs coupled;
2. the chapter plan on the string: open and attitude loop (slack, bow, |PC| vs paid-out);
3. closed loop, chapter plan, beads N = 20 vs coupled, nominal and from the chapter's deviations;
4. substep convergence (taut plan, attitude loop, N = 20).
Prints JSON lines (one per run) and markdown tables for docs/truth_plant.md.
"""
import argparse
import json
import math
import sys
import time

import numpy as np

from tsr_controller.control_law import TrackingController
from tsr_plant import model, scenario
from tsr_plant.beads import TetherConfig
from tsr_plant.plant_core import Plant, PlantConfig
from tsr_planner import ocp

DT = 0.1


def planned(min_tension=None):
    res = ocp.plan(ocp.PlannerConfig(min_tether_tension_N=min_tension))
    if not res.ok:
        raise SystemExit(f"plan failed: {res.reason}")
    return res.dense(1.0)


def fly(traj, variant, n_beads=20, substeps=40, mode="open", deviation=False, t_end=None):
    tf = float(traj.t[-1])
    t_end = tf if t_end is None else t_end
    tether = TetherConfig(n_beads=n_beads, substeps=substeps)
    plant = Plant(PlantConfig(variant=variant, initial_state=tuple(scenario.initial_state(deviation)),
                              end_time_s=0.0, tether=tether))
    law = TrackingController()
    rec = {"t": [], "x": [], "bow": [], "slack": [], "tC": [], "tP": [], "l0": [], "cost": []}
    t0 = time.perf_counter()
    periods = int(round(t_end / DT))
    for k in range(periods):
        t = k * DT
        if t > tf:
            x_ref, u_ref = traj.x[-1], np.zeros(4)
        else:
            x_ref, _ = traj.sample(t)
            _, u_ref = traj.sample(min(t + 0.5 * DT, tf))
        if mode == "closed":
            u = law.command(plant.x, x_ref, u_ref).u
        elif mode == "closed_l0":  # length loop on the deployer's own paid-out length and rate
            rep = plant.tether_state()
            x_meas = plant.x.copy()
            x_meas[0], x_meas[1] = rep["paid_out_length_m"], rep["paid_out_rate_mps"]
            u = law.command(x_meas, x_ref, u_ref).u
        elif mode == "attitude":
            u = np.array(u_ref, dtype=float)
            g = law.gains
            u[3] = np.clip(u[3] - (g.k_pph * (plant.x[4] - x_ref[4]) + g.k_dph * (plant.x[5] - x_ref[5])),
                           -scenario.PLANT_LIMITS.thrust_max, scenario.PLANT_LIMITS.thrust_max)
        else:
            u = u_ref
        t1 = time.perf_counter()
        plant.advance(u)
        rec["cost"].append(time.perf_counter() - t1)
        rep = plant.tether_state()
        rec["t"].append(t + DT)
        rec["x"].append(plant.x.copy())
        rec["bow"].append(rep["max_bow_m"])
        rec["slack"].append(rep["slack"] if variant == "beads" else rep["tension_C_N"] < 0)
        rec["tC"].append(rep["tension_C_N"])
        rec["tP"].append(rep["tension_P_N"])
        rec["l0"].append(rep["paid_out_length_m"])
    wall = time.perf_counter() - t0
    x = np.array(rec["x"])
    c_end = model.point_C(x[-1])
    err = float(np.linalg.norm(c_end - np.array(scenario.CAPTURE_POINT_XZ_M)))
    i_max = int(np.argmax(rec["bow"]))
    out = {"variant": variant, "n_beads": n_beads if variant == "beads" else None, "substeps": substeps,
           "mode": mode, "deviation": deviation, "t_end_s": round(t_end, 3),
           "final_C_xz_m": [round(float(v), 4) for v in c_end], "final_error_C_m": round(err, 4),
           "final_l_m": round(float(x[-1, 0]), 4), "final_paid_out_m": round(rec["l0"][-1], 4),
           "paid_out_minus_l_m": round(rec["l0"][-1] - float(x[-1, 0]), 4),
           "final_phi_deg": round(math.degrees(x[-1, 4]), 3),
           "max_abs_phi_deg": round(float(np.degrees(np.max(np.abs(x[:, 4])))), 3),
           "slack_percent": round(100.0 * float(np.mean(rec["slack"])), 2),
           "first_slack_s": next((round(t, 1) for t, s in zip(rec["t"], rec["slack"]) if s), None),
           "max_bow_m": round(rec["bow"][i_max], 3), "max_bow_at_s": round(rec["t"][i_max], 1),
           "max_bow_at_l_m": round(float(x[i_max, 0]), 1),
           "min_tension_C_N": round(float(np.min(rec["tC"])), 5), "max_tension_C_N": round(float(np.max(rec["tC"])), 4),
           "max_tension_P_N": round(float(np.max(rec["tP"])), 4),
           "median_ms_per_period": round(1e3 * float(np.median(rec["cost"])), 4), "wall_s": round(wall, 2)}
    if variant == "beads":
        out["beads_at_end"] = plant.beads.k
    return out, x, rec


def bow_profile(rec, x, every_s=20.0):
    rows = []
    for t_mark in np.arange(every_s, rec["t"][-1] + 1e-9, every_s):
        i = int(round(t_mark / DT)) - 1
        lo = max(0, i - int(every_s / DT) + 1)
        rows.append((round(t_mark), round(float(x[i, 0]), 1), round(rec["l0"][i] - float(x[i, 0]), 3),
                     round(float(np.max(rec["bow"][lo:i + 1])), 2),
                     round(100.0 * float(np.mean(rec["slack"][lo:i + 1])), 1)))
    return rows


def table(results, title):
    finest = max(n for v, n in results if v == "beads")
    c_ref = np.array(results[("beads", finest)][0]["final_C_xz_m"])
    print(f"\n{title}\n")
    print(f"| plant | final C (x, z) [m] | Δ to N={finest} [m] | error to capture [m] | paid-out − l [m] | "
          "slack % | max bow [m] (at l) | max T_C [N] | ms/period |")
    print("|---|---|---|---|---|---|---|---|---|")
    for (v, n), (out, _, _) in results.items():
        c = np.array(out["final_C_xz_m"])
        name = f"beads N={n}" if v == "beads" else v
        print(f"| {name} | ({c[0]:.2f}, {c[1]:.2f}) | {np.linalg.norm(c - c_ref):.3f} | {out['final_error_C_m']:.3f} | "
              f"{out['paid_out_minus_l_m']:.3f} | {out['slack_percent']:.1f} | {out['max_bow_m']:.2f} "
              f"({out['max_bow_at_l_m']:.0f} m) | {out['max_tension_C_N']:.3f} | {out['median_ms_per_period']:.3f} |",
              flush=True)


def sweep(traj, mode, ns, label):
    results = {}
    for variant, n in [("coupled", 0)] + [("beads", n) for n in ns]:
        out, x, rec = fly(traj, variant, n_beads=n or 20, mode=mode)
        out["case"] = label
        print(json.dumps(out), flush=True)
        results[(variant, n)] = (out, x, rec)
    table(results, f"{label} (mode {mode})")
    return results


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="N = 5, 20 only; no substep study")
    ap.add_argument("--closed-only", action="store_true", help="only the closed-loop runs")
    a = ap.parse_args(argv)
    ns = (5, 20) if a.quick else (5, 10, 20, 40)
    taut, chapter = planned(0.01), planned()
    tf = float(chapter.t[-1])
    if a.closed_only:
        return closed(chapter, tf)
    sweep(taut, "attitude", ns, "convergence in N: taut plan (T_C >= 0.01 N)")
    res = sweep(chapter, "attitude", ns, "chapter plan (needs a pushing tether 12-90 s)")
    out20, x20, rec20 = res[("beads", 20)]
    print("\nbeads N=20, chapter plan, attitude loop, per 20 s: | t [s] | l=|PC| [m] | paid-out − l [m] | "
          "max bow [m] | slack % |")
    for row in bow_profile(rec20, x20):
        print("| " + " | ".join(str(v) for v in row) + " |")
    out, _, _ = fly(chapter, "beads", mode="open")
    out["case"] = "chapter plan fully open loop"
    print(json.dumps(out), flush=True)
    closed(chapter, tf)
    if not a.quick:
        for sub in (10, 20, 80):
            out, _, _ = fly(taut, "beads", n_beads=20, substeps=sub, mode="attitude")
            out["case"] = "substeps, taut plan, attitude loop"
            print(json.dumps(out), flush=True)


def closed(chapter, tf):
    print("", flush=True)
    for variant, mode in (("coupled", "closed"), ("beads", "closed"), ("beads", "closed_l0")):
        for dev in (False, True):
            out, x, rec = fly(chapter, variant, mode=mode, deviation=dev, t_end=tf + 20.0)
            out["case"] = "closed loop, chapter plan"
            i_tf = int(round(tf / DT)) - 1
            out["error_C_at_tf_m"] = round(float(np.linalg.norm(model.point_C(x[i_tf])
                                                                - np.array(scenario.CAPTURE_POINT_XZ_M))), 4)
            print(json.dumps(out), flush=True)


if __name__ == "__main__":
    main()
