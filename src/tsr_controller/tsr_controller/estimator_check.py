"""A short open-loop flight with a known thrust profile, to check the estimator against the plant's truth.

The plant (beads or a straight variant) is flown with `known_profile` (deployer braking, sinusoidal body
thrust, an attitude PD on the estimated attitude) or `bowing_profile` (sideways thrust, a bowed taut line); each period the navigation sensor samples the truth, the
estimator steps, and the truth is recorded beside the estimate. Used by tests/test_estimator.py,
bench/bench_estimator.py and docs/estimation.md. No ROS.
"""
from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from tsr_plant.actuators import ActuatorConfig, Actuators
from tsr_plant.beads import TetherConfig
from tsr_plant.model import body_to_orbital, point_B, point_C, robot_velocity, tether_force_at_C, velocity_C
from tsr_plant.navigation import NavSensor, NavSensorConfig, line_force_at_C
from tsr_plant.plant_core import Plant, PlantConfig

from .estimator import EstimatorConfig, LineForceEstimator, discrete_model


def known_profile(t: float, phi: float, phi_dot: float) -> np.ndarray:
    """u = [l_ddot0, F_Bx, F_Bz, F_M]: the reel brakes at 0.1 m/s^2 for 20 s (the line goes taut and drags
    the robot, 0.1-0.3 N), then holds its rate (the line goes slack); body thrust 0.1 N and 0.05 N sinusoids
    (periods 20 s, 15 s); attitude PD on the estimated attitude, within the 0.2 N thrust limit."""
    return np.array([-0.1 if t < 20.0 else 0.0,
                     0.1 * math.sin(2 * math.pi * t / 20.0),
                     0.05 * math.cos(2 * math.pi * t / 15.0),
                     float(np.clip(-2.0 * phi - 3.0 * phi_dot, -0.2, 0.2))])


def bowing_profile(t: float, phi: float, phi_dot: float) -> np.ndarray:
    """u: the reel brakes gently (0.03 m/s^2) while the robot thrusts 0.1 N sideways (+z_B) and 0.02 N out:
    the line stays taut (0.1 N at C) but bows, its direction at C turning 25-30 deg off the chord P-C by
    1 km, and the reel tension grows to twice the tension at C (the line's Coriolis load). Attitude PD."""
    return np.array([-0.03, 0.02, 0.1, float(np.clip(-2.0 * phi - 3.0 * phi_dot, -0.2, 0.2))])


@dataclasses.dataclass
class FlightRecord:
    """Per control period (K rows): t [s]; estimate, truth and measurement of r_C, v_C (K, 2) [m, m/s];
    estimated line force and its 1-sigma (K, 2) [N]; truth line force at C (beads: tension of the last
    segment along it; straight plants: model.tether_force_at_C, tension and shear, under the period's input), and the force the estimator's point mass m_B should see on the beads plant, whose robot
    also carries the lumped m_C of half a segment at C: f_eff = (m_B f_line - m_C F_thrust) / (m_B + m_C)
    (K, 2) [N]; f_ext: the constant force over [t_k, t_k+1) that, with the applied thrust, carries the
    true B of period k to that of k+1 in the estimator's own point-mass model (least squares; what its
    force state estimates by definition; last row NaN) (K, 2) [N]; tension at C and P (K,) [N]; estimator
    wall time per step (K,) [s]."""

    t: np.ndarray
    r_est: np.ndarray
    r_true: np.ndarray
    r_meas: np.ndarray
    v_est: np.ndarray
    v_true: np.ndarray
    v_meas: np.ndarray
    f_est: np.ndarray
    f_sigma: np.ndarray
    f_true: np.ndarray
    f_eff: np.ndarray
    f_ext: np.ndarray
    tension_C: np.ndarray
    tension_P: np.ndarray
    step_s: np.ndarray


def fly(variant: str = "beads", n_beads: int = 10, duration_s: float = 40.0,
        sensor: NavSensorConfig | None = None, estimator: EstimatorConfig | None = None,
        profile=known_profile, actuators: ActuatorConfig | None = None) -> FlightRecord:
    """Fly `profile` for duration_s on the plant; see FlightRecord. With `actuators` the plant flies what the
    actuator model delivers (drops, scale, misalignment: tsr_plant.actuators) while the estimator is given the
    command, clipped to the plant limits, as a controller knows it."""
    est_cfg = estimator or EstimatorConfig()
    cfg = PlantConfig(variant=variant, end_time_s=duration_s, control_period_s=est_cfg.period_s,
                      tether=TetherConfig(n_beads=n_beads))
    plant, nav_sensor, est = Plant(cfg), NavSensor(sensor), LineForceEstimator(est_cfg)
    acts = Actuators(actuators)
    held = np.zeros(4)
    m_b = cfg.params.m_B
    u = np.zeros(4)
    rows: dict[str, list] = {f.name: [] for f in dataclasses.fields(FlightRecord)}
    rv_b, thrust = [], []  # true [r_B, v_B] and applied orbital thrust per period, for f_ext
    while not plant.finished:
        nav, dep = nav_sensor.measure_plant(plant)
        t0 = time.perf_counter()
        out = est.step(plant.t, nav, dep, u[1:4])
        rows["step_s"].append(time.perf_counter() - t0)
        u_next = profile(plant.t, out.phi, out.phi_dot)
        commanded, _ = plant.saturate(u_next)
        if acts.accept():
            held = u_next
        u_dyn = np.asarray(acts.apply(plant.t, held), dtype=float)
        applied, _ = plant.saturate(u_dyn)  # what the dynamics see
        b = plant.beads
        if b is not None:
            r_true, v_true, f_true = b.r_c.copy(), b.v_c.copy(), line_force_at_C(b)
            f_thrust = body_to_orbital(applied[1:3], b.phi)
            f_eff = (m_b * f_true - b.m_c * f_thrust) / (m_b + b.m_c)
            t_c, t_p = float(b.tension[-1]), float(b.tension[0])
            rv_b.append(np.concatenate([b.robot_point_B(), b.robot_velocity_B()]))
            phi_mid = b.phi + 0.5 * est_cfg.period_s * b.phi_dot
        else:
            rep = plant.tether_state()
            r_true, v_true = point_C(plant.x), velocity_C(plant.x)
            t_p = rep["tension_P_N"]
            # the straight tether's force on the robot under this period's input: tension along -e, and the
            # shear along e_theta that a straight (rigid) line carries
            t_c, shear = tether_force_at_C(plant.x, applied, variant, **dataclasses.asdict(cfg.params))
            th = plant.x[2]
            f_true = f_eff = (-t_c * np.array([math.cos(th), -math.sin(th)])
                              + shear * np.array([-math.sin(th), -math.cos(th)]))
            rv_b.append(np.concatenate([point_B(plant.x, cfg.params.d), robot_velocity(plant.x, cfg.params.d)]))
            phi_mid = plant.x[4] + 0.5 * est_cfg.period_s * plant.x[5]
        thrust.append(body_to_orbital(applied[1:3], phi_mid))
        for name, value in (("t", plant.t), ("r_est", out.r_C), ("r_true", r_true), ("r_meas", nav.r_C),
                            ("v_est", out.v_C), ("v_true", v_true), ("v_meas", nav.v_C), ("f_est", out.force_C),
                            ("f_sigma", np.sqrt(np.diag(out.force_C_cov))), ("f_true", f_true),
                            ("f_eff", f_eff), ("tension_C", t_c), ("tension_P", t_p)):
            rows[name].append(value)
        plant.advance(u_dyn)
        u = commanded
    rows["f_ext"] = _held_force(np.array(rv_b), np.array(thrust), est_cfg)
    return FlightRecord(**{k: np.array(v) for k, v in rows.items()})


def _held_force(rv_b: np.ndarray, thrust: np.ndarray, cfg: EstimatorConfig) -> np.ndarray:
    """Per period k, the force f held over [t_k, t_k+1) with rv_b[k+1] = Phi rv_b[k] + Gamma (thrust[k] + f)."""
    phi, gamma, _ = discrete_model(cfg)
    g = gamma[:4]
    resid = rv_b[1:] - rv_b[:-1] @ phi[:4, :4].T - thrust[:-1] @ g.T
    f = np.linalg.lstsq(g, resid.T, rcond=None)[0].T
    return np.vstack([f, np.full((1, 2), np.nan)])
