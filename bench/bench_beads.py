"""Beads (lumped-mass string tether) plant benchmarks (JSON lines): cost per 0.1 s control period vs N.

Cost per period is measured with the line fully deployed (k = N beads active, 1414 m, taut and swinging),
the largest chain of a chapter flight; one CasADi call per period through the buffer interface, plus the
numpy bookkeeping of Plant.advance (saturation, x, tension report). Target: <= 1 ms at N = 20.
Wall time (median, min, max of 5 x 200 periods) and the process CPU time (median): on a machine
shared with other jobs the CPU time is the cost, the wall time what a run sees.
"""
import json
import statistics
import time

import numpy as np

from tsr_plant import scenario
from tsr_plant.beads import TetherConfig
from tsr_plant.plant_core import Plant, PlantConfig

X_FULL = (1414.2, 0.0, 0.785, 0.002, 0.785, 0.002)


def cost_per_period_ms(n_beads, substeps, periods=200, repeats=5):
    cfg = PlantConfig(variant="beads", initial_state=X_FULL, end_time_s=0.0,
                      tether=TetherConfig(n_beads=n_beads, substeps=substeps))
    t0 = time.perf_counter()
    plant = Plant(cfg)
    u = np.array([0.0, 0.01, -0.01, 0.0])
    plant.advance(u)  # builds the CasADi function for this chain
    build_s = time.perf_counter() - t0
    assert plant.beads.k == n_beads
    times, cpu = [], []
    for _ in range(repeats):
        t1, c1 = time.perf_counter(), time.process_time()
        for _ in range(periods):
            plant.advance(u)
        times.append((time.perf_counter() - t1) / periods * 1e3)
        cpu.append((time.process_time() - c1) / periods * 1e3)
    return statistics.median(times), min(times), max(times), build_s, statistics.median(cpu)


def main():
    default = TetherConfig().substeps
    for n, sub in [(n, default) for n in (5, 10, 20, 40, 80)] + [(20, s) for s in (10, 40, 80) if s != default]:
        med, lo, hi, build, cpu = cost_per_period_ms(n, sub)
        print(json.dumps({"bench": "beads_cost_per_period", "n_beads": n, "substeps": sub, "control_period_s": 0.1,
                          "median_ms": round(med, 4), "min_ms": round(lo, 4), "max_ms": round(hi, 4),
                          "cpu_median_ms": round(cpu, 4), "first_call_incl_build_s": round(build, 3),
                          "target_ms": 1.0 if (n == 20 and sub == default) else None}), flush=True)
    # a whole deployment from the chapter's initial state: beads split off as the line pays out
    plant = Plant(PlantConfig(variant="beads", end_time_s=0.0, initial_state=tuple(scenario.initial_state())))
    t0, c0 = time.perf_counter(), time.process_time()
    per = []
    for _ in range(2300):
        t1 = time.perf_counter()
        plant.advance([-0.02, 0.0, 0.0, 0.0])
        per.append(time.perf_counter() - t1)
    print(json.dumps({"bench": "beads_deploy_flight", "n_beads": 20, "substeps": TetherConfig().substeps, "sim_s": 230.0,
                      "beads_at_end": plant.beads.k, "wall_s_incl_builds": round(time.perf_counter() - t0, 2),
                      "cpu_s_incl_builds": round(time.process_time() - c0, 2),
                      "median_ms_per_period": round(1e3 * statistics.median(per), 4),
                      "p99_ms_per_period": round(1e3 * float(np.percentile(per, 99)), 3)}), flush=True)


if __name__ == "__main__":
    main()
