"""Navigation sensor and line-force estimator benchmarks (JSON lines): cost per 0.1 s control period [us].

The estimator steps on a synthetic stream (C on a straight line at 10 m/s, readings noisy as
tsr_plant.navigation's typical sensor), so the cost is the filter's alone: one prediction + one update
(+ the latency replay of `latency` predictions, + the pseudo-measurement update when on) and the
ApproachInputs it returns. Wall time (median, min, max of 5 x 2000 periods) and process CPU time
(median): on a shared machine the CPU time is the cost. Ratio to the 0.1 s period in `fraction_of_period`.
"""
import json
import statistics
import time

import numpy as np

from tsr_controller.estimator import EstimatorConfig, LineForceEstimator
from tsr_plant.navigation import (TYPICAL_DEPLOYER_NOISE_STD, TYPICAL_NAV_NOISE_STD, DeployerReading, NavReading,
                                  NavSensor, NavSensorConfig)

PERIODS, REPEATS, DT = 2000, 5, 0.1


def _truth(k):
    t = k * DT
    nav = NavReading(t, [1.0 + 10.0 * t, -0.1 * t], [10.0, -0.1], 1e-3, 0.0)
    return nav, DeployerReading(t, 1.0 + 10.0 * t, 10.0, 0.05)


NOISE = dict(nav_noise_std=TYPICAL_NAV_NOISE_STD, deployer_noise_std=TYPICAL_DEPLOYER_NOISE_STD)


def _readings(latency):
    sensor = NavSensor(NavSensorConfig(**NOISE, nav_latency_periods=latency, seed=1))
    return [sensor.measure(*_truth(k)) for k in range(PERIODS)]


def _timed(fn):
    wall, cpu = [], []
    for _ in range(REPEATS):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append((time.perf_counter() - t0) / PERIODS * 1e6)
        cpu.append((time.process_time() - c0) / PERIODS * 1e6)
    return statistics.median(wall), min(wall), max(wall), statistics.median(cpu)


def main():
    truths = [_truth(k) for k in range(PERIODS)]

    def sense():
        s = NavSensor(NavSensorConfig(**NOISE))
        for n, d in truths:
            s.measure(n, d)

    med, lo, hi, cpu = _timed(sense)
    print(json.dumps({"bench": "nav_sensor_cost_per_period", "median_us": round(med, 1), "min_us": round(lo, 1),
                      "max_us": round(hi, 1), "cpu_median_us": round(cpu, 1)}), flush=True)
    for latency, pseudo in ((0, 0.0), (2, 0.0), (0, 0.02), (10, 0.02)):
        readings = _readings(latency)
        thrust = np.array([0.01, 0.0, 0.0])

        def run():
            est = LineForceEstimator(EstimatorConfig(tension_pseudo_std_N=pseudo))
            for k, (n, d) in enumerate(readings):
                est.step(k * DT, n, d, thrust)

        med, lo, hi, cpu = _timed(run)
        print(json.dumps({"bench": "estimator_cost_per_period", "nav_latency_periods": latency,
                          "tension_pseudo_std_N": pseudo, "median_us": round(med, 1), "min_us": round(lo, 1),
                          "max_us": round(hi, 1), "cpu_median_us": round(cpu, 1),
                          "fraction_of_period": round(cpu * 1e-6 / DT, 5)}), flush=True)


if __name__ == "__main__":
    main()
