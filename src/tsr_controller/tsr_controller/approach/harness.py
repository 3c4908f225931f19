"""Fly an approach on tsr_plant.plant_core.Plant (the truth plant 'beads' or a straight model) and measure.

Per control period, as core_loop does: sensor -> ApproachInputs (deployer readings; line force at C from a
perfect load cell unless disabled) -> controller.command -> actuators -> plant.advance. The beads' states
are read only for the metrics and the load-cell stand-in (inputs.truth_line_force), never by the controller.

  python -m tsr_controller.approach.harness --approach tether-aware --tf 230 --beads 20 --noise --json
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time

import numpy as np

from tsr_plant import scenario
from tsr_plant.actuators import ActuatorConfig, Actuators
from tsr_plant.beads import TetherConfig
from tsr_plant.model import ModelError, Params
from tsr_plant.plant_core import Plant, PlantConfig
from tsr_plant.sensors import Sensor, SensorConfig

from . import controller as ctl
from .inputs import from_measurement, truth_line_force

# the upper ends of chapter_dispersions.yaml's sensor noise: l, l_dot, theta, theta_dot, phi, phi_dot
SENSOR_NOISE = (0.01, 0.002, 2.0e-5, 2.0e-6, 5.0e-4, 1.0e-4)
HOLD_S = 20.0  # terminal capture phase checked over [t_f, t_f + HOLD_S]


@dataclasses.dataclass(frozen=True)
class FlightSpec:
    approach: str = "tether-aware"
    t_f: float = 230.0
    variant: str = "beads"
    n_beads: int = 20
    EA_scale: float = 1.0  # truth EA = scale * nominal (the controller keeps the nominal)
    mu_scale: float = 1.0  # truth mu = scale * nominal
    alpha_s: float = 0.01
    deviation: bool = True
    noise: bool = True
    seed: int = 0
    load_cell: bool = True  # line force at C measured (perfect); False: the controller goes without
    substeps: int = 20
    # dispersions (bench/approach_study.py dispersed): the controller keeps the nominal model
    truth: tuple = ()  # (name, value) pairs of tsr_plant.model.Params for the plant only (m_B, I_B, d, ...)
    actuator: ActuatorConfig = ActuatorConfig()  # thrust scale, misalignment, deploy scale/bias, drops
    sensor_bias: tuple = (0.0,) * 6  # [l, l_dot, theta, theta_dot, phi, phi_dot]
    latency_periods: int = 0
    x0_offset: tuple = (0.0,) * 6  # added to the initial state (after the chapter's deviations)


def build_plant(spec: FlightSpec, truth: Params):
    x0 = scenario.initial_state(deviation=spec.deviation) + np.asarray(spec.x0_offset, float)
    tether = TetherConfig(EA_N=TetherConfig().EA_N * spec.EA_scale, alpha_s=spec.alpha_s, n_beads=spec.n_beads,
                          substeps=spec.substeps)
    cfg = PlantConfig(variant=spec.variant, params=truth, initial_state=tuple(x0), end_time_s=spec.t_f + HOLD_S,
                      tether=tether)
    noise = SENSOR_NOISE if spec.noise else (0.0,) * 6
    sensor = Sensor(SensorConfig(noise_std=noise, bias=spec.sensor_bias, latency_periods=spec.latency_periods,
                                 seed=spec.seed))
    return Plant(cfg), sensor, Actuators(spec.actuator)


def deployer_readings(plant) -> tuple[float, float, float]:
    """(paid-out length, rate, tension at P) as /tsr/deployer/state reports them."""
    st = plant.tether_state()
    return st["paid_out_length_m"], st["paid_out_rate_mps"], st["tension_P_N"]


def fly(spec: FlightSpec, cfg: ctl.ApproachConfig | None = None, controller=None, record: bool = False) -> dict:
    """One flight; returns the metrics (and, with record, the time series under 'series')."""
    nominal = Params()
    truth = nominal.replace(mu=nominal.mu * spec.mu_scale).replace(**dict(spec.truth))
    cfg = cfg or ctl.default_config(spec.approach, spec.t_f)
    c0 = time.process_time()
    if controller is None:
        controller = ctl.build(cfg)
    plan_cpu = time.process_time() - c0
    plant, sensor, actuators = build_plant(spec, truth)
    period_ns = plant.config.period_ns
    k_f = int(round(spec.t_f / plant.config.control_period_s))
    u_hold = np.zeros(4)
    rows, fuel, fuel_tf, slack, sat_deploy, bows = [], 0.0, 0.0, 0, 0, []
    status, reason = "ok", ""
    c1 = time.process_time()
    while not plant.finished:
        t_ns = plant.t_ns
        y = sensor.measure(plant.x)
        l0, l0_dot, t_p = deployer_readings(plant)
        lf = truth_line_force(plant) if spec.load_cell else None
        inp = from_measurement(t_ns * 1e-9, y, l0, l0_dot, t_p, lf)
        u = controller.command(t_ns, inp)
        if actuators.accept():
            u_hold = u
        try:
            applied, _ = plant.advance(actuators.apply(plant.t, u_hold))
        except FloatingPointError as exc:
            status, reason = "diverged", str(exc)
            break
        f = float(np.sum(np.abs(applied[1:]))) * plant.config.control_period_s
        fuel += f
        if plant.k <= k_f:
            fuel_tf += f
        st = plant.tether_state()
        slack += bool(st["slack"])
        bows.append(st["max_bow_m"])
        sat_deploy += applied[0] in (plant.config.limits.deploy_accel_min, plant.config.limits.deploy_accel_max)
        if record or plant.k in (k_f, k_f + int(round(HOLD_S / plant.config.control_period_s))):
            peak = (float(plant.beads.tension_max[-1]), float(plant.beads.tension_max[0])) if plant.beads else (
                st["tension_C_N"], st["tension_P_N"])
            rows.append((plant.t, *plant_point_C(plant), st["tension_C_N"], st["tension_P_N"], st["max_bow_m"],
                         st["paid_out_length_m"], st["chord_length_m"], *applied, *peak))
    fly_cpu = time.process_time() - c1
    cap = np.asarray(scenario.CAPTURE_POINT_XZ_M)
    arr = np.array(rows) if rows else np.zeros((0, 15))
    err = {round(r[0], 6): float(np.hypot(r[1] - cap[0], r[2] - cap[1])) for r in arr}
    out = {"approach": spec.approach, "t_f": spec.t_f, "variant": spec.variant, "n_beads": spec.n_beads,
           "EA_scale": spec.EA_scale, "mu_scale": spec.mu_scale, "alpha_s": spec.alpha_s, "seed": spec.seed,
           "noise": spec.noise, "deviation": spec.deviation, "load_cell": spec.load_cell, "status": status,
           "reason": reason,
           "error_tf_m": err.get(round(spec.t_f, 6), math.nan),
           "error_tf20_m": err.get(round(spec.t_f + HOLD_S, 6), math.nan),
           "fuel_tf_Ns": fuel_tf, "fuel_total_Ns": fuel,
           "slack_percent": 100.0 * slack / max(1, plant.k), "max_bow_m": float(max(bows) if bows else 0.0),
           "translation_saturated_percent": 100.0 * controller.saturated / max(1, plant.k),
           "deploy_saturated_percent": 100.0 * sat_deploy / max(1, plant.k),
           "plan_cpu_s": plan_cpu, "fly_cpu_s": fly_cpu, "sim_s": plant.t}
    if record:
        hold = arr[(arr[:, 0] >= spec.t_f - 1e-9) & (arr[:, 0] <= spec.t_f + HOLD_S + 1e-9)]
        out["max_error_hold_m"] = float(np.max(np.hypot(hold[:, 1] - cap[0], hold[:, 2] - cap[1]))) if hold.size \
            else math.nan
        out["series"] = arr
    if plant.tether_stats is not None:
        st = plant.tether_stats
        out["peak_tension_C_N"] = st["max_substep_tension_C_N"]
        out["peak_tension_P_N"] = st["max_substep_tension_P_N"]
    out["captured"] = bool(status == "ok" and out["error_tf_m"] <= 0.5 and out["error_tf20_m"] <= 0.5)
    return out


def plant_point_C(plant) -> tuple[float, float]:
    x = plant.x
    return x[0] * math.cos(x[2]), -x[0] * math.sin(x[2])


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m tsr_controller.approach.harness",
                                description="fly an approach on the truth plant and print its metrics")
    p.add_argument("--approach", choices=ctl.APPROACHES, default="tether-aware")
    p.add_argument("--tf", type=float, default=230.0)
    p.add_argument("--variant", default="beads")
    p.add_argument("--beads", type=int, default=20)
    p.add_argument("--ea-scale", type=float, default=1.0)
    p.add_argument("--mu-scale", type=float, default=1.0)
    p.add_argument("--alpha", type=float, default=0.01)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-noise", action="store_true")
    p.add_argument("--nominal", action="store_true", help="start without the chapter's deviations")
    p.add_argument("--no-load-cell", action="store_true")
    p.add_argument("--json", action="store_true")
    return p


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def main(argv=None) -> int:
    parser = build_parser()
    parser.__class__ = _Parser
    a = parser.parse_args(argv)
    try:
        spec = FlightSpec(approach=a.approach, t_f=a.tf, variant=a.variant, n_beads=a.beads, EA_scale=a.ea_scale,
                          mu_scale=a.mu_scale, alpha_s=a.alpha, deviation=not a.nominal, noise=not a.no_noise,
                          seed=a.seed, load_cell=not a.no_load_cell)
        out = fly(spec)
    except (ModelError, ctl.ApproachConfigError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except RuntimeError as exc:  # the guidance has no solution (GuidanceError): a result, not bad input
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(json.dumps(out) if a.json else "\n".join(f"{k}: {v}" for k, v in out.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
