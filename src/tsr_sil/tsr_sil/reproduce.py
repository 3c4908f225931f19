"""`tsr-reproduce`: the chapter's experiments E1-E3 as SIL runs, tabulated next to the chapter's numbers.

E1 (Fig. 5.3) plans on the rod and on the coupled model, each flown on the coupled plant with only
   the attitude loop closed (the tether and thrust follow u*): final position error of C.
E2 (Fig. 5.6) the coordinated closed loop from the chapter's deviations: tracking errors, settling.
E3 (Figs. 5.4-5.5) fuel of the proposed method (coupled plan, coordinated control) against the
   traditional one (rod plan, separate loops), both from the deviations, and of the plans alone.

--section approaches (or all): the chapter's method (coupled plan, coordinated control, as E2: the ROS graph)
   against the tether-aware approach (its own guidance, line-force estimator, typical navigation noise: the core
   loop, tsr_sil.fly) on the coupled plant and on beads (--beads N), both from the deviations, t_f = --tf:
   C's error at t_f and at t_f + 20 s (the chapter's runs end at t_f: n/a), fuel to t_f, peak line tension
   at C and P (beads: over every integrator substep; the straight plant reports no peak: n/a), captured.
"""
from __future__ import annotations

import argparse

from tsr_msgs_py.cli_checks import OneLineParser, number  # errors: one stderr line, exit 2
import json
import math
import sys
from pathlib import Path

from . import sil
from .spec import SpecError

SECTIONS = ("experiments", "approaches", "all")
APPROACH_PLANTS = ("coupled", "beads")
CHAPTER = {"e1_rod_plan_final_error_m": 174.0, "e1_coupled_plan_final_error_m": 3.34,
           "e3_fuel_reduction_percent": 40.0}


def _args(**kw) -> argparse.Namespace:
    args = sil.build_parser().parse_args([])
    args.json = True
    for k, v in kw.items():
        setattr(args, k.replace("-", "_"), v)
    return args


def experiments(out_dir: Path | None, progress, plant_model: str = "coupled") -> dict:
    """E1-E3 with the plant integrating `plant_model` (beads: the truth plant, plus the tension-floor plan)."""
    runs = {}

    def run(name, **kw):
        bag = out_dir / f"{name}.mcap" if out_dir else None
        progress(f"{name}: {kw} on the {plant_model} plant")
        runs[name] = sil.run(_args(bag=bag, plant_model=plant_model, quiet=True, **kw))
        return runs[name]

    e1_rod = run("e1_rod_plan", model="rod", controller="attitude-only")
    e1_cpl = run("e1_coupled_plan", model="coupled", controller="attitude-only")
    e2 = run("e2_closed_loop", model="coupled", controller="coordinated", deviation=True)
    e3_trad = run("e3_traditional", model="rod", controller="traditional", deviation=True)
    proposed, traditional = e2["fuel"]["total"], e3_trad["fuel"]["total"]
    result = {
        "e1_rod_plan_final_error_m": e1_rod["final_error_C_m"],
        "e1_coupled_plan_final_error_m": e1_cpl["final_error_C_m"],
        "e2_final_error_C_m": e2["final_error_C_m"],
        "e2_settling_time_s": e2["settling_time_s"],
        "e2_max_error_l_m": e2["max_error_l"], "e2_max_error_theta_rad": e2["max_error_theta"],
        "e2_max_error_phi_rad": e2["max_error_phi"],
        "e3_fuel_proposed_Ns": e2["fuel"], "e3_fuel_traditional_Ns": e3_trad["fuel"],
        "e3_fuel_total_proposed_Ns": proposed, "e3_fuel_total_traditional_Ns": traditional,
        "e3_fuel_reduction_percent": 100.0 * (traditional - proposed) / traditional if traditional else None,
        "e3_final_error_C_traditional_m": e3_trad["final_error_C_m"],
        "e3_plan_fuel_proposed_Ns": e2["plan_fuel"], "e3_plan_fuel_traditional_Ns": e3_trad["plan_fuel"],
        "plant_model": plant_model,
        "plans": {k: v["plan"] for k, v in runs.items()},
        "chapter": CHAPTER,
        "runs": runs,
    }
    if plant_model == "beads":
        run("tension_floor", model="coupled", controller="coordinated", deviation=True, min_tension=0.01)
        result["tension_floor"] = {name: _tether_row(runs[name]) for name in ("e2_closed_loop", "tension_floor")}
    result["tether"] = {name: _tether_row(r) for name, r in runs.items()}
    return result


def _tether_row(r: dict) -> dict:
    t = r.get("tether") or {}  # None: not the beads plant
    return {"final_error_C_m": r["final_error_C_m"], "fuel_total_Ns": r["fuel"]["total"],
            "slack_percent": r.get("slack_percent"), "max_bow_m": t.get("max_bow_m", 0.0),
            "final_paid_out_m": t.get("final_paid_out_m"), "final_chord_PC_m": t.get("final_chord_PC_m"),
            "min_tension_C_N": r.get("min_tether_tension_N")}


def approach_specs(tf_s: float, beads: int, seed: int = 0) -> dict:
    """(approach, plant) -> the RunSpec the tether-aware rows fly (validated here: SpecError names the field)."""
    from tsr_plant.navigation import TYPICAL_DEPLOYER_NOISE_STD, TYPICAL_NAV_NOISE_STD

    from .spec import RunSpec

    sensors = {"nav_noise_std": list(TYPICAL_NAV_NOISE_STD), "deployer_noise_std": list(TYPICAL_DEPLOYER_NOISE_STD)}
    out = {}
    for plant in APPROACH_PLANTS:
        out[("tether-aware", plant)] = RunSpec(approach="tether-aware", plant_model=plant, deviation=True, tf_s=tf_s,
                                               beads=beads if plant == "beads" else None, sensors=sensors,
                                               sensor_seed=seed)
    return out


def _approach_row(approach: str, plant: str, runner: str, s: dict) -> dict:
    """One row of the comparison from a RunSummary: what exists, None (n/a) otherwise."""
    cap = s.get("capture")  # an approach with its own guidance: the error at t_f and at the end (t_f + 20 s)
    t = s.get("tether") or {}
    if cap is not None:
        err_tf, err_hold, fuel = cap["error_C_at_tf_m"], cap["error_C_end_m"], cap["fuel_to_tf_Ns"]
    else:  # the chapter's run ends at t_f
        err_tf, err_hold, fuel = s["final_error_C_m"], None, s["fuel"]["total"]
    return {"approach": approach, "plant": plant, "runner": runner, "tf_s": s["tf_s"], "sim_time_s": s["sim_time_s"],
            "status": s["status"], "error_C_tf_m": err_tf, "error_C_tf_plus_20_m": err_hold, "fuel_to_tf_Ns": fuel,
            "peak_tension_C_N": t.get("peak_substep_tension_C_N"), "peak_tension_P_N": t.get("peak_substep_tension_P_N"),
            "min_tension_C_N": s.get("min_tether_tension_N"), "max_bow_m": t.get("max_bow_m"),
            "captured": bool(s["captured"])}


def approach_comparison(out_dir: Path | None, progress, tf_s: float = 230.0, beads: int = 20, seed: int = 0) -> dict:
    """The chapter's method (E2's run: coupled plan, coordinated, from the deviations, the ROS graph) and the
    tether-aware approach (the core loop) on each of APPROACH_PLANTS; rows in that order."""
    import tsr_sil

    specs = approach_specs(tf_s, beads, seed)  # bad values fail here, before any flight
    rows, runs = [], {}
    for plant in APPROACH_PLANTS:
        name = f"chapter_{plant}"
        bag = out_dir / f"{name}.mcap" if out_dir else None
        extra = {"beads": beads} if plant == "beads" else {}
        progress(f"{name}: chapter method (coupled plan, coordinated), t_f {tf_s:g} s, on the {plant} plant")
        runs[name] = sil.run(_args(bag=bag, plant_model=plant, quiet=True, model="coupled", controller="coordinated",
                                   deviation=True, tf=tf_s, **extra))
        rows.append(_approach_row("chapter", plant, "ROS graph", runs[name]))
        name = f"tether_aware_{plant}"
        progress(f"{name}: tether-aware (estimator, typical navigation noise), t_f {tf_s:g} s + 20 s hold, on the "
                 f"{plant} plant (core loop)")
        runs[name] = tsr_sil.fly(specs[("tether-aware", plant)])
        rows.append(_approach_row("tether-aware", plant, "core loop", runs[name]))
    return {"tf_s": float(tf_s), "beads": int(beads), "seed": int(seed), "rows": rows, "runs": runs}


def _num(v, fmt: str) -> str:
    return "n/a" if v is None or not (isinstance(v, (int, float)) and math.isfinite(v)) else format(v, fmt)


def _metres(v) -> str:
    """An error of C: mm resolution, a smaller one in scientific notation (not '0.000')."""
    return _num(v, ".1e") if v is not None and math.isfinite(v) and 0 < abs(v) < 1e-3 else _num(v, ".3f")


def format_approach_table(c: dict) -> str:
    """The comparison as a Markdown table (n/a: the run does not give that number)."""
    head = ("approach", "plant", "runner", "err C t_f [m]", "err C t_f+20 s [m]", "fuel to t_f [N s]",
            "peak T_C / T_P [N]", "min T_C [N]", "captured")
    lines = [f"chapter method vs tether-aware, from the deviations, t_f = {c['tf_s']:g} s, beads N = {c['beads']}, "
             f"navigation noise seed {c.get('seed', 0)} (tether-aware; the chapter's sensor is ideal)",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in c["rows"]:
        plant = f"beads N={c['beads']}" if r["plant"] == "beads" else r["plant"]
        peak = ("n/a" if r["peak_tension_C_N"] is None else
                f"{_num(r['peak_tension_C_N'], '.2f')} / {_num(r['peak_tension_P_N'], '.2f')}")
        cells = (r["approach"], plant, r["runner"], _metres(r["error_C_tf_m"]), _metres(r["error_C_tf_plus_20_m"]),
                 _num(r["fuel_to_tf_Ns"], ".1f"), peak, _num(r["min_tension_C_N"], ".3f"),
                 ("yes" if r["captured"] else "no") + ("" if r["status"] == "ok" else f" ({r['status']})"))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def format_table(r: dict) -> str:
    plant = r.get("plant_model", "coupled")
    rows = [
        (f"E1 rod plan on {plant} plant, final error of C [m]", r["e1_rod_plan_final_error_m"], "174"),
        (f"E1 coupled plan on {plant} plant, final error of C [m]", r["e1_coupled_plan_final_error_m"], "3.34"),
        ("E2 closed loop from deviations, final error of C [m]", r["e2_final_error_C_m"], "small"),
        ("E2 settling time (C within 0.05 m of plan) [s]", r["e2_settling_time_s"], "fast"),
        ("E3 fuel, proposed (coupled plan, coordinated) [N s]", r["e3_fuel_total_proposed_Ns"], "-"),
        ("E3 fuel, traditional (rod plan, separate) [N s]", r["e3_fuel_total_traditional_Ns"], "-"),
        ("E3 fuel reduction [%]", r["e3_fuel_reduction_percent"], "40"),
    ]
    width = max(len(r[0]) for r in rows)
    lines = [f"{'experiment'.ljust(width)}  {'here':>10}  chapter"]
    lines += [f"{name.ljust(width)}  {value:10.3f}  {chap}" if isinstance(value, (int, float)) and math.isfinite(value)
              else f"{name.ljust(width)}  {'never':>10}  {chap}" for name, value, chap in rows]
    for label in ("proposed", "traditional"):
        f = r[f"e3_fuel_{label}_Ns"]
        lines.append(f"  {label}: F_Bx {f['F_Bx']:.3f}, F_Bz {f['F_Bz']:.3f}, F_M {f['F_M']:.3f} N s")
    lines.append(f"plant: {r.get('plant_model', 'coupled')}")
    for name, row in r.get("tether", {}).items():
        bow = row["max_bow_m"] or 0.0
        paid = row["final_paid_out_m"]
        lines.append(f"  {name}: C {row['final_error_C_m']:.3f} m, fuel {row['fuel_total_Ns']:.1f} N s, slack "
                     f"{(row['slack_percent'] or 0.0):.1f} %, max bow {bow:.1f} m"
                     + (f", paid out {paid:.0f} m for |PC| {row['final_chord_PC_m']:.0f} m" if paid else ""))
    return "\n".join(lines)


def main(argv=None) -> int:
    p = OneLineParser(prog="tsr-reproduce", description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=None, help="directory for bags and results.json")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plant-model", default="coupled", choices=sil.PLANT_MODELS,
                   help="plant for every experiment E1-E3 (beads: the truth plant, adds the tension-floor plan)")
    p.add_argument("--section", default="experiments", choices=SECTIONS,
                   help="experiments: E1-E3 (default); approaches: the chapter's method vs the tether-aware approach "
                        "on the coupled plant and on beads (4 flights; docs/approach.md section 11); all: both")
    p.add_argument("--tf", type=number(float, 1.0, 5000.0), default=230.0, metavar="S",
                   help="approaches: t_f of both methods [s] (default 230, the chapter's; the capture point is fixed, "
                        "so a much shorter t_f is infeasible: at 180 s both planners refuse, in one line, exit 1)")
    p.add_argument("--beads", type=number(int, 1, 200), default=20, metavar="N",
                   help="approaches: beads of the truth plant (default 20)")
    p.add_argument("--seed", type=number(int, 0, 2**31 - 1), default=0, metavar="S",
                   help="approaches: seed of the tether-aware runs' navigation and deployer noise (default 0)")
    args = p.parse_args(argv)
    if args.section != "experiments":
        try:
            approach_specs(args.tf, args.beads, args.seed)
        except SpecError as exc:
            print(f"tsr-reproduce: error: {exc}", file=sys.stderr)
            return 2
    if args.out:
        try:
            args.out.mkdir(parents=True, exist_ok=True)
            probe = args.out / ".tsr-reproduce-write-test"
            probe.write_text("")
            probe.unlink()
        except OSError as exc:
            print(f"tsr-reproduce: --out {args.out}: cannot write there ({exc.strerror or exc})", file=sys.stderr)
            return 2

    def progress(msg):
        print(f"[tsr-reproduce] {msg}", file=sys.stderr, flush=True)

    try:
        result = {} if args.section == "approaches" else experiments(args.out, progress, args.plant_model)
        if args.section != "experiments":
            result["approaches"] = approach_comparison(args.out, progress, args.tf, args.beads, args.seed)
    except (RuntimeError, TimeoutError) as exc:  # a failed run (ChildDied, a failed plan and an infeasible
        # guidance OCP, GuidanceError, are RuntimeErrors)
        print(f"tsr-reproduce: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("tsr-reproduce: interrupted", file=sys.stderr)
        return 130
    if args.out:
        (args.out / "results.json").write_text(json.dumps(result, indent=2))
    if args.json:
        out = {k: v for k, v in result.items() if k != "runs"}
        if "approaches" in out:
            out["approaches"] = {k: v for k, v in out["approaches"].items() if k != "runs"}
        print(json.dumps(out))
    else:
        tables = [] if args.section == "approaches" else [format_table(result)]
        if "approaches" in result:
            tables.append(format_approach_table(result["approaches"]))
        print("\n\n".join(tables))
    return 0


if __name__ == "__main__":
    sys.exit(main())
