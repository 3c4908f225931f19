"""`tsr-reproduce`: the chapter's experiments E1-E3 as SIL runs, tabulated next to the chapter's numbers.

E1 (Fig. 5.3) plans on the rod and on the coupled model, each flown on the coupled plant with only
   the attitude loop closed (the tether and thrust follow u*): final position error of C.
E2 (Fig. 5.6) the coordinated closed loop from the chapter's deviations: tracking errors, settling.
E3 (Figs. 5.4-5.5) fuel of the proposed method (coupled plan, coordinated control) against the
   traditional one (rod plan, separate loops), both from the deviations, and of the plans alone.
"""
from __future__ import annotations

import argparse

from tsr_msgs_py.cli_checks import OneLineParser  # errors: one stderr line, exit 2
import json
import math
import sys
from pathlib import Path

from . import sil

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
                   help="plant for every experiment (beads: the truth plant, adds the tension-floor plan)")
    args = p.parse_args(argv)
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
        result = experiments(args.out, progress, args.plant_model)
    except (RuntimeError, TimeoutError) as exc:  # a failed run (ChildDied is a RuntimeError)
        print(f"tsr-reproduce: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("tsr-reproduce: interrupted", file=sys.stderr)
        return 130
    if args.out:
        (args.out / "results.json").write_text(json.dumps(result, indent=2))
    if args.json:
        print(json.dumps({k: v for k, v in result.items() if k != "runs"}))
    else:
        print(format_table(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
