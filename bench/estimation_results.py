"""Results of docs/estimation.md: the line-force estimator on short open-loop beads flights (JSON lines).

  .venv/bin/python bench/estimation_results.py        # ~3 min on 2 shared cores
Flights: tsr_controller.estimator_check.known_profile (40 s: the reel brakes, the line drags the robot, then
goes slack at 20 s) and bowing_profile (120 s: sideways thrust, a taut bowed line); the typical sensor of
tsr_plant.navigation; seeds 1-3 (the spread is printed). Errors are taken over t > 5 s:
  pos_rms / vel_rms      rms(estimate - truth) per axis (x, z) [m, m/s]; the sensor's noise is 0.03 m, 0.003 m/s
  pos_ratio / vel_ratio  rms(estimate - truth) / rms(reading - truth), per axis (with latency the reading is
                         also late, so the ratio includes the delay)
  f_err_p50 / p90 / max  |estimated force - line force at C| [N] (tension of the last segment along it)
  f_ext_err_p50 / p90    |estimate - f_ext| [N]: f_ext is the held force that carries the true B from period
                         to period in the estimator's own point-mass model (what the filter estimates)
  plant_p50              |f_ext - line force| [N]: the beads plant's share (robot carries half a segment
                         m_C, accretion while no bead exists, tension varying within a period)
"""
from __future__ import annotations

import dataclasses
import json

import numpy as np

from tsr_controller.estimator import EstimatorConfig
from tsr_controller.estimator_check import bowing_profile, fly, known_profile
from tsr_plant.actuators import ActuatorConfig
from tsr_plant.navigation import TYPICAL_DEPLOYER_NOISE_STD, TYPICAL_NAV_NOISE_STD, NavSensorConfig

SEEDS = (1, 2, 3)


def _rms(a):
    return np.sqrt(np.mean(a**2, axis=0))


def metrics(r):
    m = (r.t > 5.0) & np.isfinite(r.f_ext[:, 0])
    e = np.hypot(*(r.f_est - r.f_true)[m].T)
    ex = np.hypot(*(r.f_est - r.f_ext)[m].T)
    return {"pos_rms": _rms((r.r_est - r.r_true)[m]).tolist(), "vel_rms": _rms((r.v_est - r.v_true)[m]).tolist(),
            "pos_ratio": (_rms((r.r_est - r.r_true)[m]) / _rms((r.r_meas - r.r_true)[m])).tolist(),
            "vel_ratio": (_rms((r.v_est - r.v_true)[m]) / _rms((r.v_meas - r.v_true)[m])).tolist(),
            "f_err_p50": float(np.median(e)), "f_err_p90": float(np.percentile(e, 90)), "f_err_max": float(e.max()),
            "f_ext_err_p50": float(np.median(ex)), "f_ext_err_p90": float(np.percentile(ex, 90)),
            "plant_p50": float(np.median(np.hypot(*(r.f_ext - r.f_true)[m].T))),
            "sigma_f_median": float(np.median(r.f_sigma[m, 0]))}


def case(label, n_beads, duration, profile, latency=0, actuators=None, **est):
    rows = []
    for seed in SEEDS:
        sensor = NavSensorConfig(nav_noise_std=TYPICAL_NAV_NOISE_STD, deployer_noise_std=TYPICAL_DEPLOYER_NOISE_STD,
                                 nav_latency_periods=latency, seed=seed)
        rows.append(metrics(fly(n_beads=n_beads, duration_s=duration, sensor=sensor, profile=profile,
                                estimator=EstimatorConfig(**est), actuators=actuators)))
    out = {"case": label, "n_beads": n_beads, "nav_latency_periods": latency, **est}
    if actuators is not None:
        out["actuators"] = {k: v for k, v in dataclasses.asdict(actuators).items()
                            if v != getattr(ActuatorConfig(), k)}
    for key in rows[0]:
        vals = np.array([r[key] for r in rows])
        out[key] = np.round(vals.mean(axis=0), 4).tolist()
        out[key + "_spread"] = [np.round(vals.min(axis=0), 4).tolist(), np.round(vals.max(axis=0), 4).tolist()]
    print(json.dumps(out), flush=True)


def main():
    for n in (10, 20, 40, 80):
        case("known", n, 40.0, known_profile)
    for lat in (1, 2, 5):
        case("known", 20, 40.0, known_profile, latency=lat)
    for psd in (1e-5, 1e-4, 1e-3, 1e-2):
        for pseudo in (0.0, 0.02, 0.05):
            case("known", 20, 40.0, known_profile, force_psd=psd, tension_pseudo_std_N=pseudo)
    for pseudo in (0.0, 0.02, 0.05):
        case("bowing", 20, 120.0, bowing_profile, tension_pseudo_std_N=pseudo)
    for acts in (ActuatorConfig(thrust_scale=(0.9, 0.9, 0.9)), ActuatorConfig(misalignment_rad=(0.05, 0.05)),
                 ActuatorConfig(command_drop_probability=0.1, seed=2)):
        case("known", 20, 40.0, known_profile, actuators=acts)


if __name__ == "__main__":
    main()
