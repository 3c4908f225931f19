"""Registered approaches side by side on the straight `coupled` plant and on beads strings (docs/approach.md
section 14.1): estimator in the loop, typical navigation/deployer noise, the chapter's deviations. One JSON line
per flight on stdout.

  PYTHONPATH=... .venv/bin/python bench/approach_coupled_ablation.py [--approaches A ...] [--cases 300:0:coupled ...]

A case is t_f:seed:plant with plant `coupled` or `beadsN` (N beads), e.g. 230:0:beads20.
"""
from __future__ import annotations

import argparse
import json
import sys

DEFAULT_APPROACHES = ["tether-aware", "tether-aware-first-sample-slack-hold", "tether-aware-first-sample",
                      "tether-aware-first-sample-slack", "tether-aware-first-sample-hold", "tether-aware-nominal"]
DEFAULT_CASES = ["300:0:coupled", "300:1:coupled", "300:2:coupled", "230:0:coupled", "230:1:coupled",
                 "230:2:coupled"]


def parse_case(text: str) -> tuple[float, int, dict]:
    """(t_f [s], sensor seed, RunSpec plant fields) from 't_f:seed:plant'; ValueError with the reason."""
    try:
        tf, seed, plant = text.split(":")
        tf_s, sensor_seed = float(tf), int(seed)
    except ValueError:
        raise ValueError(f"case {text!r}: expected t_f:seed:plant, e.g. 300:0:coupled") from None
    if tf_s <= 0 or sensor_seed < 0:
        raise ValueError(f"case {text!r}: t_f must be > 0 and the seed >= 0")
    if plant == "coupled":
        return tf_s, sensor_seed, {"plant_model": "coupled"}
    if plant.startswith("beads") and plant[5:].isdigit() and int(plant[5:]) >= 2:
        return tf_s, sensor_seed, {"plant_model": "beads", "beads": int(plant[5:])}
    raise ValueError(f"case {text!r}: plant must be coupled or beadsN (N >= 2)")


def fly(approach: str, tf_s: float, seed: int, plant: dict) -> dict:
    import tsr_sil
    from tsr_plant.navigation import TYPICAL_DEPLOYER_NOISE_STD, TYPICAL_NAV_NOISE_STD
    from tsr_sil.spec import RunSpec

    noise = {"nav_noise_std": list(TYPICAL_NAV_NOISE_STD), "deployer_noise_std": list(TYPICAL_DEPLOYER_NOISE_STD)}
    s = tsr_sil.fly(RunSpec(**plant, approach=approach, deviation=True, tf_s=tf_s, sensors=noise,
                            sensor_seed=seed))
    cap, teth = s["capture"] or {}, s["tether"] or {}
    return {"approach": approach, "plant": plant.get("plant_model") + (f" N={plant['beads']}" if "beads" in plant
                                                                         else ""),
            "tf_s": tf_s, "seed": seed, "status": s["status"], "err_tf_m": cap.get("error_C_at_tf_m"),
            "err_end_m": cap.get("error_C_end_m"), "max_err_hold_m": cap.get("max_error_C_hold_m"),
            "fuel_to_tf_Ns": cap.get("fuel_to_tf_Ns"), "peak_T_C_N": teth.get("peak_substep_tension_C_N"),
            "peak_T_P_N": teth.get("peak_substep_tension_P_N")}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--approaches", nargs="+", default=DEFAULT_APPROACHES)
    p.add_argument("--cases", nargs="+", default=DEFAULT_CASES, help="t_f:seed:plant, e.g. 300:0:coupled")
    a = p.parse_args(argv)
    from tsr_sil import approaches
    unknown = [n for n in a.approaches if n not in approaches.APPROACHES]
    try:
        if unknown:
            raise ValueError(f"unknown approach {unknown[0]!r} (known: {', '.join(approaches.APPROACHES)})")
        cases = [parse_case(c) for c in a.cases]
    except ValueError as exc:
        print(f"approach_coupled_ablation: {exc}", file=sys.stderr)
        return 2
    for tf_s, seed, plant in cases:
        for name in a.approaches:
            print(json.dumps(fly(name, tf_s, seed, plant)), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
