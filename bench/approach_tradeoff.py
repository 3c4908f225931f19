"""Trade-off of the registered approaches over final times: beads N, the chapter's deviations, typical navigation
and deployer noise, estimator in the loop (docs/approach.md section 17). One JSON line per flight on stdout.

  PYTHONPATH=src/tsr_plant:src/tsr_planner:src/tsr_controller:src/tsr_msgs_py:src/tsr_sil \\
      .venv/bin/python bench/approach_tradeoff.py --approaches tether-aware,free-flyer --tf 230,260,300,400 \\
      --beads 20,40 [--seeds 0]
"""
from __future__ import annotations

import argparse
import json
import sys
import time


def _list(kind):
    def parse(text):
        try:
            return [kind(x) for x in text.split(",") if x]
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r}: expected a comma-separated list") from None
    return parse


def fly(approach: str, tf: float, beads: int, seed: int) -> dict:
    from tsr_plant.navigation import TYPICAL_DEPLOYER_NOISE_STD, TYPICAL_NAV_NOISE_STD

    import tsr_sil
    from tsr_sil.spec import RunSpec

    spec = RunSpec(plant_model="beads", beads=beads, approach=approach, deviation=True, tf_s=tf,
                   sensors={"nav_noise_std": list(TYPICAL_NAV_NOISE_STD),
                            "deployer_noise_std": list(TYPICAL_DEPLOYER_NOISE_STD)}, sensor_seed=seed)
    c0 = time.process_time()
    s = tsr_sil.fly(spec)
    cap, teth = s["capture"] or {}, s["tether"] or {}
    return {"approach": approach, "tf": tf, "beads": beads, "seed": seed, "status": s["status"],
            "captured": s["captured"], "err_tf": cap.get("error_C_at_tf_m"), "err_end": cap.get("error_C_end_m"),
            "fuel": cap.get("fuel_to_tf_Ns"), "pTC": teth.get("peak_substep_tension_C_N"),
            "pTP": teth.get("peak_substep_tension_P_N"), "cpu": time.process_time() - c0}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--approaches", type=_list(str), default=["tether-aware", "free-flyer"])
    p.add_argument("--tf", type=_list(float), default=[230.0, 260.0, 300.0, 400.0])
    p.add_argument("--beads", type=_list(int), default=[20, 40])
    p.add_argument("--seeds", type=_list(int), default=[0])
    a = p.parse_args(argv)
    for approach in a.approaches:
        for tf in a.tf:
            for beads in a.beads:
                for seed in a.seeds:
                    print(json.dumps(fly(approach, tf, beads, seed)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
