"""Approach costs (docs/approach.md): guidance solve, controller decision, whole truth-plant flight.

CPU times (process_time) and wall; the machine is shared, so compare the ratios within one run."""
import json
import time

import numpy as np

from tsr_controller.approach import controller as ctl
from tsr_controller.approach import harness
from tsr_controller.approach.inputs import ApproachInputs


def main():
    for approach in ("free-flyer", "tether-aware"):
        cfg = ctl.default_config(approach, 230.0)
        w0, c0 = time.perf_counter(), time.process_time()
        c = ctl.build(cfg)
        print(json.dumps({"bench": "approach_guidance", "approach": approach, "t_f": 230.0,
                          "cpu_s": round(time.process_time() - c0, 3), "wall_s": round(time.perf_counter() - w0, 3)}))
        inp = ApproachInputs(50.0, (400.0, -120.0), (6.0, -2.0), 0.3, 0.0, 430.0, 6.0, 0.06, (-0.05, 0.015))
        n = 2000
        c0 = time.process_time()
        for k in range(n):
            c.command(k * 100_000_000, inp)
        print(json.dumps({"bench": "approach_command", "approach": approach,
                          "cpu_us_per_call": round((time.process_time() - c0) / n * 1e6, 1)}))
        spec = harness.FlightSpec(approach=approach, t_f=230.0, n_beads=20)
        cc = ctl.ApproachController(cfg, c.reference)
        w0 = time.perf_counter()
        out = harness.fly(spec, cfg=cfg, controller=cc)
        wall = time.perf_counter() - w0
        print(json.dumps({"bench": "approach_flight_beads", "approach": approach, "n_beads": 20, "sim_s": out["sim_s"],
                          "cpu_s": round(out["fly_cpu_s"], 3), "wall_s": round(wall, 3),
                          "real_time_factor_cpu": round(out["sim_s"] / out["fly_cpu_s"], 1),
                          "real_time_factor_wall": round(out["sim_s"] / wall, 1)}))


if __name__ == "__main__":
    main()
