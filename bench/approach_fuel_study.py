"""Fuel vs t_f vs miss vs peak tension with the estimator in the loop: energy and fuel guidance, free-flyer baseline.

  PYTHONPATH=src/tsr_plant:src/tsr_planner:src/tsr_controller:src/tsr_msgs_py:src/tsr_sil \\
      .venv/bin/python bench/approach_fuel_study.py [--approach tether-aware tether-aware-fuel free-flyer] \\
      [--beads 20 40] [--tf 230 260 300 400] [--seeds 0] [--shard k/K] > OUT.jsonl
  .venv/bin/python bench/approach_fuel_study.py --plans [--tf ...]     # the plans alone (+ the no-line bound)
  .venv/bin/python bench/approach_fuel_study.py --table OUT.jsonl ...   # the markdown table of flown rows

Every flight: `tsr_sil.fly` (the registered approach as `tsr-sil --approach` flies it), beads, the chapter's
deviations, typical navigation and deployer noise (TYPICAL_*_NOISE_STD), t_f + 20 s hold. Besides the summary,
the commands are recorded per period to split the fuel to t_f per thruster and into the guidance's feed-forward
(in body axes, |F_ff,Bx| + |F_ff,Bz|) and the rest (feedback, the cancelled line-force deviation, the attitude).
One JSON line per flight (docs/approach.md section 16).
"""
from __future__ import annotations

import argparse
import itertools
import json
import time

import numpy as np

from tsr_plant.navigation import TYPICAL_DEPLOYER_NOISE_STD, TYPICAL_NAV_NOISE_STD

import tsr_sil
from tsr_sil import approaches
from tsr_sil.spec import RunSpec

RECORDED = "fuel-study-recorded"


def _recording_factory(inner_name: str, record: list):
    inner = approaches.APPROACHES[inner_name]

    def factory(spec, trajectory, **kw):
        from tsr_controller.approach import laws
        ctrl = inner(spec, trajectory, **kw)
        law = ctrl.approach
        law_command = law.command

        def command(t_ns, inp):
            u = law_command(t_ns, inp)
            ref = law.last_reference
            e, e_dot = np.asarray(inp.r_C) - ref.r, np.asarray(inp.v_C) - ref.v
            pd = -law.mass * (law.k_p * e + law.k_d * e_dot)
            dev = np.zeros(2) if inp.line_force_C is None else -(np.asarray(inp.line_force_C) - ref.line_force)
            record.append((t_ns * 1e-9, *u, *laws.body_from_world(ref.thrust_ff, inp.phi),
                           *laws.body_from_world(pd, inp.phi), *laws.body_from_world(dev, inp.phi)))
            return u
        law.command = command
        return ctrl
    factory.uses_plan = False
    return factory


VARIANTS = {"tether-aware": "energy", "tether-aware-fuel": "fuel"}  # approaches a --reel-ceiling applies to


def fly_row(approach: str, beads: int, tf: float, seed: int, dump: str | None = None,
            reel_ceiling: float | None = None, plan_thrust: float | None = None) -> dict:
    record: list = []
    changes, notes = {}, []
    if reel_ceiling is not None:  # the tether-aware reel's outer-loop ceiling (laws.ReelGains.ceiling_C, shipped 4)
        from tsr_controller.approach import laws
        changes["reel"] = laws.ReelGains(ceiling_C=reel_ceiling)
        notes.append(f"ceiling_C={reel_ceiling:g}")
    if plan_thrust is not None:  # the guidance's thrust bound (ApproachConfig.plan_thrust_max_N, shipped 0.15 N)
        changes["plan_thrust_max_N"] = plan_thrust
        notes.append(f"plan |F| <= {plan_thrust:g} N")
    if changes:
        label = f"{approach} ({', '.join(notes)})"
        approaches.register(label, approaches._navigation_factory("tether-aware", guidance_cost=VARIANTS[approach],
                                                                  **changes))
        approach = label
    approaches.register(RECORDED, _recording_factory(approach, record))
    spec = RunSpec(plant_model="beads", beads=beads, approach=RECORDED, deviation=True, tf_s=tf,
                   sensors={"nav_noise_std": list(TYPICAL_NAV_NOISE_STD),
                            "deployer_noise_std": list(TYPICAL_DEPLOYER_NOISE_STD)}, sensor_seed=seed)
    c0 = time.process_time()
    s = tsr_sil.fly(spec)
    cpu = time.process_time() - c0
    r = np.array(record)
    if dump:
        np.save(dump, r)  # per period: t, u (4), feed-forward, PD, line-force deviation (body x, z each)
    t, u, ff, pd, dev = r[:, 0], r[:, 1:5], r[:, 5:7], r[:, 7:9], r[:, 9:11]
    dt = np.full(t.size, 1.0 / float(spec.rate_hz))  # zero-order hold over one control period
    m = t < tf - 1e-9
    per = {name: float(np.sum(np.abs(u[m, i + 1]) * dt[m])) for i, name in enumerate(("F_Bx", "F_Bz", "F_M"))}
    cap, teth = s["capture"] or {}, s["tether"] or {}
    fuel = cap.get("fuel_to_tf_Ns")
    return {"approach": approach, "beads": beads, "tf_s": tf, "seed": seed, "status": s["status"],
            "reason": s.get("reason") or s.get("status_reason"),
            "captured": s["captured"], "error_tf_m": cap.get("error_C_at_tf_m"),
            "error_end_m": cap.get("error_C_end_m"), "max_error_hold_m": cap.get("max_error_C_hold_m"),
            "fuel_to_tf_Ns": fuel, "commanded_fuel_to_tf_Ns": per,
            # integral |part| per body axis (x, z) to t_f of the translation command's three parts (before saturation;
            # they are not additive: the parts cancel in part)
            "parts_to_tf_Ns": {name: [float(np.sum(np.abs(v[m, i]) * dt[m])) for i in (0, 1)]
                               for name, v in (("feedforward", ff), ("pd", pd), ("line_force_deviation", dev))},
            "feedforward_fuel_to_tf_Ns": float(np.sum(np.abs(ff[m]).sum(axis=1) * dt[m])),
            "peak_T_C_N": teth.get("peak_substep_tension_C_N"), "peak_T_P_N": teth.get("peak_substep_tension_P_N"),
            "max_bow_m": teth.get("max_bow_m"), "slack_percent": s["slack_percent"],
            "saturation_percent": s["saturation_percent"], "cpu_s": cpu, "wall_s": s["wall_s"]}


def plan_rows(tfs) -> list:
    """The guidance plans alone from the nominal start: fuel on the chord axes of the energy and the fuel plan, and
    the same fuel OCP without the line (floor and braking tension 0): the transfer's own minimum."""
    from tsr_controller.approach import guidance as gd
    from tsr_controller.approach.inputs import cartesian_from_polar
    from tsr_plant import scenario
    from tsr_plant.model import Params

    p = Params()
    r0, v0 = cartesian_from_polar(scenario.initial_state(deviation=False))
    rows = []
    for tf in tfs:
        for name, g in (("energy", gd.BrakeGuidanceConfig()), ("fuel", gd.BrakeGuidanceConfig(cost="fuel")),
                        ("fuel, no line", gd.BrakeGuidanceConfig(cost="fuel", tension_floor_N=0.0,
                                                                 tension_brake_N=0.0)),
                        ("energy, no line", gd.BrakeGuidanceConfig(tension_floor_N=0.0, tension_brake_N=0.0)),
                        # the bound: no line, |F| <= 0.2 sqrt 2 N (contains the plant's 0.2 N per body axis), no
                        # regularisation terms: the least integral |F_along| + |F_across| of the transfer itself
                        ("fuel, no line, |F| <= 0.283 N, no regularisation", gd.BrakeGuidanceConfig(
                            cost="fuel", tension_floor_N=0.0, tension_brake_N=0.0, thrust_max_N=0.2 * 2**0.5,
                            fuel_energy_weight=0.0, fuel_rate_weight=0.0))):
            try:
                s = gd.plan(tf, r0, v0, scenario.CAPTURE_POINT_XZ_M, p.m_B, p.omega, g)
            except gd.GuidanceError as exc:
                rows.append({"plan": name, "tf_s": tf, "error": str(exc)})
                continue
            fn = np.linalg.norm(s["F"], axis=0)
            rows.append({"plan": name, "tf_s": tf, "fuel_chord_axes_Ns": s["fuel_chord_axes_Ns"],
                         "thrust_impulse_Ns": float(np.trapezoid(fn, s["t"])),
                         "line_impulse_Ns": float(np.trapezoid(s["T"], s["t"])),
                         "nodes_at_bound_percent": float(100 * np.mean(fn > 0.999 * g.thrust_max_N)),
                         "solve_s": s["solve_s"], "iterations": s["iterations"]})
    return rows


def table(paths) -> str:
    """The markdown trade-off table of flight rows (JSON lines files), sorted by t_f, string, seed, approach."""
    rows = [json.loads(line) for path in paths for line in open(path) if line.strip()]
    order = {"free-flyer": 0, "tether-aware": 1, "tether-aware-fuel": 2}
    rows.sort(key=lambda r: (r["tf_s"], r["beads"], r["seed"], order.get(r["approach"], 9), r["approach"]))
    f = lambda v, d=3: "n/a" if v is None else f"{v:.{d}f}"  # noqa: E731
    out = ["| t_f [s] | N | seed | approach | err t_f / t_f+20 [m] | fuel to t_f [N s] | F_Bx / F_Bz / F_M [N s] "
           "| feed-forward [N s] | peak T_C / T_P [N] | sat. F_Bx / F_Bz | captured | ≤ 2 N |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        c, sat = r["commanded_fuel_to_tf_Ns"], r["saturation_percent"]
        low = r["peak_T_C_N"] <= 2.0 and r["peak_T_P_N"] <= 2.0
        name = r["approach"].replace("|", "\\|")  # a label may hold |F|
        out.append(f"| {r['tf_s']:.0f} | {r['beads']} | {r['seed']} | {name} | {f(r['error_tf_m'])} / "
                   f"{f(r['error_end_m'])} | {f(r['fuel_to_tf_Ns'], 1)} | {c['F_Bx']:.1f} / {c['F_Bz']:.1f} / "
                   f"{c['F_M']:.1f} | {r['feedforward_fuel_to_tf_Ns']:.1f} | {r['peak_T_C_N']:.2f} / "
                   f"{r['peak_T_P_N']:.2f} | {sat.get('F_Bx', 0):.1f} / {sat.get('F_Bz', 0):.1f} % | "
                   f"{'**yes**' if r['captured'] else 'no'} | {'yes' if low else 'no'} |")
    return "\n".join(out)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--approach", nargs="+", default=["tether-aware", "tether-aware-fuel", "free-flyer"])
    p.add_argument("--beads", type=int, nargs="+", default=[20, 40])
    p.add_argument("--tf", type=float, nargs="+", default=[230.0, 260.0, 300.0, 400.0])
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--shard", default="0/1", help="k/K: fly every K-th flight from the k-th")
    p.add_argument("--reel-ceiling", type=float, default=None,
                   help="tether-aware approaches: the reel outer loop's ceiling_C (shipped 4)")
    p.add_argument("--plan-thrust", type=float, default=None,
                   help="tether-aware approaches: the guidance's thrust bound plan_thrust_max_N [N] (shipped 0.15)")
    p.add_argument("--plans", action="store_true", help="the plans only (no flight)")
    p.add_argument("--table", nargs="+", metavar="JSONL", help="print the markdown table of these rows (no flight)")
    a = p.parse_args(argv)
    if a.table:
        print(table(a.table))
        return 0
    if a.plans:
        for row in plan_rows(a.tf):
            print(json.dumps(row), flush=True)
        return 0
    try:
        k, n = (int(v) for v in a.shard.split("/"))
        if not 0 <= k < n:
            raise ValueError
    except ValueError:
        p.error(f"--shard {a.shard!r} must be k/K with 0 <= k < K")
    unknown = [x for x in a.approach if x not in (VARIANTS if a.reel_ceiling is not None or a.plan_thrust is not None
                                                 else approaches.APPROACHES)]
    if unknown:
        p.error(f"approach {unknown[0]!r} is not registered (known: {sorted(approaches.APPROACHES)})")
    flights = list(itertools.product(a.tf, a.beads, a.seeds, a.approach))[k::n]
    for tf, beads, seed, approach in flights:
        print(json.dumps(fly_row(approach, beads, tf, seed, reel_ceiling=a.reel_ceiling,
                                         plan_thrust=a.plan_thrust)), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
