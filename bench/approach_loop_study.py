"""The approaches in the core loop (tsr_sil.fly): the estimator in the loop vs the perfect load cell, on beads.

  PYTHONPATH=src/tsr_plant:src/tsr_planner:src/tsr_controller:src/tsr_msgs_py:src/tsr_sil \\
      .venv/bin/python bench/approach_loop_study.py [--beads 20 40] [--approach tether-aware ...] [--seeds 0]

Every flight: chapter's deviations, t_f = --tf, 20 s hold, the typical navigation and deployer noise of
docs/estimation.md (tsr_plant.navigation.TYPICAL_*_NOISE_STD). One JSON line per flight (docs/approach.md §8).
"""
from __future__ import annotations

import argparse
import json
import time

from tsr_plant.navigation import TYPICAL_DEPLOYER_NOISE_STD, TYPICAL_NAV_NOISE_STD

import tsr_sil
from tsr_sil.spec import RunSpec


def spec_of(approach: str, beads: int, tf: float, seed: int, noise: bool = True) -> RunSpec:
    sensors = {"nav_noise_std": list(TYPICAL_NAV_NOISE_STD), "deployer_noise_std": list(TYPICAL_DEPLOYER_NOISE_STD)} \
        if noise else {}
    return RunSpec(plant_model="beads", beads=beads, approach=approach, deviation=True, tf_s=tf, sensors=sensors,
                   sensor_seed=seed)


def row(spec: RunSpec) -> dict:
    c0 = time.process_time()
    s = tsr_sil.fly(spec)
    cap, teth = s["capture"] or {}, s["tether"] or {}
    return {"approach": spec.approach, "beads": spec.beads, "tf_s": spec.tf_s, "seed": spec.sensor_seed,
            "noise": bool(spec.sensors), "status": s["status"], "captured": s["captured"],
            "error_tf_m": cap.get("error_C_at_tf_m"), "error_end_m": cap.get("error_C_end_m"),
            "max_error_hold_m": cap.get("max_error_C_hold_m"), "fuel_to_tf_Ns": cap.get("fuel_to_tf_Ns"),
            "fuel_total_Ns": s["fuel"]["total"], "peak_T_C_N": teth.get("peak_substep_tension_C_N"),
            "peak_T_P_N": teth.get("peak_substep_tension_P_N"), "max_bow_m": teth.get("max_bow_m"),
            "slack_percent": s["slack_percent"], "saturation_percent": s["saturation_percent"],
            "cpu_s": time.process_time() - c0, "wall_s": s["wall_s"], "real_time_factor": s["real_time_factor"]}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--beads", type=int, nargs="+", default=[20, 40])
    p.add_argument("--approach", nargs="+", default=["tether-aware", "tether-aware-loadcell", "free-flyer"])
    p.add_argument("--tf", type=float, nargs="+", default=[230.0])
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--no-noise", action="store_true")
    a = p.parse_args(argv)
    for tf in a.tf:
        for n in a.beads:
            for approach in a.approach:
                for seed in a.seeds:
                    print(json.dumps(row(spec_of(approach, n, tf, seed, not a.no_noise))), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
