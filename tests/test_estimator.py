"""Line-force Kalman filter: exact with perfect navigation, convergence below the sensor noise on a short beads
flight with the line force tracked, CW model checked against an independent integration, latency, bad input."""
import dataclasses

import numpy as np
import pytest

from tsr_controller.approach_inputs import ApproachInputs
from tsr_controller.estimator import EstimatorConfig, LineForceEstimator
from tsr_controller.estimator_check import bowing_profile, fly
from tsr_plant.model import ModelError, Params
from tsr_plant.navigation import (TYPICAL_DEPLOYER_NOISE_STD, TYPICAL_NAV_NOISE_STD, DeployerReading, NavReading,
                                  NavSensorConfig)

NOISY = dict(nav_noise_std=TYPICAL_NAV_NOISE_STD, deployer_noise_std=TYPICAL_DEPLOYER_NOISE_STD)
EXACT = EstimatorConfig(position_std_m=0.0, velocity_std_mps=0.0, phi_std_rad=0.0, phi_dot_std_radps=0.0)


def _rms(a):
    return np.sqrt(np.mean(a**2, axis=0))


@pytest.fixture(scope="module")
def noisy_flight():
    """N = 10 beads, 40 s: 20 s of the reel braking (line taut, 0.1-0.3 N drag), then slack; typical noise."""
    return fly(n_beads=10, duration_s=40.0, sensor=NavSensorConfig(**NOISY, seed=1))


def test_perfect_navigation_gives_the_exact_state():
    r = fly(n_beads=10, duration_s=20.0, estimator=EXACT)
    assert np.max(np.abs(r.r_est - r.r_true)) < 1e-9  # m, at ranges up to 200 m
    assert np.max(np.abs(r.v_est - r.v_true)) < 1e-9  # m/s


def test_filter_model_agrees_with_the_straight_tether_model():
    """On the coupled plant the tether's force on the robot is known in closed form (model.tether_force_at_C,
    tension and shear): the force that carries the true B between periods in the filter's CW point-mass model
    (f_ext) is that force, and with perfect readings the estimate follows it."""
    r = fly(variant="coupled", duration_s=40.0, estimator=EXACT)
    assert np.max(np.hypot(*r.f_true.T)) > 0.25
    gap = np.hypot(*(r.f_ext - r.f_true)[:-1].T)
    assert np.max(gap) < 2e-4  # N; measured 4.6e-5 (the force varies within a period)
    e = np.hypot(*(r.f_est - r.f_true)[r.t > 5.0].T)
    assert np.median(e) < 0.005  # N; measured 0.0023 (one period of lag on a ramping force)


def test_position_and_velocity_errors_shrink_below_the_sensor_noise(noisy_flight):
    r = noisy_flight
    m = r.t > 5.0
    pos = _rms((r.r_est - r.r_true)[m]) / _rms((r.r_meas - r.r_true)[m])
    vel = _rms((r.v_est - r.v_true)[m]) / _rms((r.v_meas - r.v_true)[m])
    assert np.all(pos < 0.3), pos  # measured 0.06-0.14
    assert np.all(vel < 1.0), vel  # measured 0.4-0.92: the x axis carries the uncertain drag


def test_line_force_follows_the_truth_after_settling(noisy_flight):
    r = noisy_flight
    assert np.max(r.tension_C) > 0.25  # the flight does drag the robot
    e_true = np.hypot(*(r.f_est - r.f_true).T)
    e_ext = np.hypot(*(r.f_est - r.f_ext).T)
    taut = (r.t >= 5.0) & (r.t < 19.95)  # reel braking, tension 0.1-0.3 N
    assert np.max(e_true[taut]) < 0.08 and np.median(e_true[taut]) < 0.02  # N; measured 0.05 / 0.011
    m = r.t > 5.0  # includes the release at 20 s and the slack line: lag of ~1 s after the step
    assert np.median(e_true[m]) < 0.02 and np.percentile(e_true[m], 90) < 0.06  # measured 0.012 / 0.038
    assert np.nanmedian(e_ext[m]) < 0.015 and np.nanpercentile(e_ext[m], 90) < 0.035  # measured 0.010 / 0.022
    # the 1-sigma the filter reports is of the order of its error away from steps
    assert 0.3 < np.median(e_true[taut]) / np.median(r.f_sigma[taut, 0]) < 3.0


def test_reel_tension_pseudo_measurement_helps_on_a_taut_line(noisy_flight):
    r = fly(n_beads=10, duration_s=40.0, sensor=NavSensorConfig(**NOISY, seed=1),
            estimator=EstimatorConfig(tension_pseudo_std_N=0.02))
    m = r.t > 5.0
    with_p = np.median(np.hypot(*(r.f_est - r.f_true)[m].T))
    without = np.median(np.hypot(*(noisy_flight.f_est - noisy_flight.f_true)[m].T))
    assert with_p < 0.8 * without  # measured 0.0079 vs 0.0119 N


def test_on_a_bowed_line_the_force_direction_is_tracked_and_the_chord_pseudo_measurement_misleads():
    """Sideways thrust for 120 s (N = 20): the line at C turns ~27 deg off the chord and T_P ~ 2 T_C. The filter
    does not assume a direction; the reel-tension pseudo-measurement along the chord does, and is biased."""
    sensor = NavSensorConfig(**NOISY, seed=1)
    nav_only = fly(n_beads=20, duration_s=120.0, sensor=sensor, profile=bowing_profile)
    pseudo = fly(n_beads=20, duration_s=120.0, sensor=sensor, profile=bowing_profile,
                 estimator=EstimatorConfig(tension_pseudo_std_N=0.02))
    r = nav_only
    chord = -r.r_true[-1] / np.hypot(*r.r_true[-1])
    off_chord = np.degrees(np.arccos(chord @ r.f_true[-1] / np.hypot(*r.f_true[-1])))
    assert off_chord > 15.0 and r.tension_P[-1] > 1.5 * r.tension_C[-1]  # measured 27 deg, 1.95
    m = r.t > 5.0
    e_nav = np.hypot(*(r.f_est - r.f_true)[m].T)
    e_pseudo = np.hypot(*(pseudo.f_est - pseudo.f_true)[m].T)
    assert np.percentile(e_nav, 90) < 0.03  # N; measured 0.013, on a 0.1-0.12 N line force
    assert np.median(e_pseudo) > 1.5 * np.median(e_nav)  # measured 0.019 vs 0.008 N (seeds 1-3)


def test_actuator_errors_go_into_the_force_not_into_the_state(noisy_flight):
    from tsr_plant.actuators import ActuatorConfig

    r = fly(n_beads=10, duration_s=40.0, sensor=NavSensorConfig(**NOISY, seed=1),
            actuators=ActuatorConfig(thrust_scale=(0.9, 0.9, 0.9), misalignment_rad=(0.05, 0.05),
                                     command_drop_probability=0.1, seed=2))
    m = r.t > 5.0
    for est, ref in ((r.r_est - r.r_true, noisy_flight.r_est - noisy_flight.r_true),
                     (r.v_est - r.v_true, noisy_flight.v_est - noisy_flight.v_true)):
        assert np.all(np.abs(_rms(est[m]) / _rms(ref[m]) - 1.0) < 0.1)
    e = np.hypot(*(r.f_est - r.f_true)[m].T)
    assert np.median(e) < 0.03  # N: the thrust error (10 % of <= 0.11 N) is part of the "line force"


def test_latency_is_compensated():
    r = fly(n_beads=10, duration_s=40.0, sensor=NavSensorConfig(**NOISY, nav_latency_periods=2, seed=1))
    m = r.t > 5.0
    assert np.all(_rms((r.r_est - r.r_true)[m]) < 0.3 * np.array(TYPICAL_NAV_NOISE_STD[:2]))
    assert np.median(np.hypot(*(r.v_est - r.v_true)[m].T)) < np.hypot(*TYPICAL_NAV_NOISE_STD[2:4])


def test_runs_are_deterministic():
    a = fly(n_beads=10, duration_s=5.0, sensor=NavSensorConfig(**NOISY, seed=3))
    b = fly(n_beads=10, duration_s=5.0, sensor=NavSensorConfig(**NOISY, seed=3))
    for f in dataclasses.fields(a):
        if f.name != "step_s":
            assert np.array_equal(getattr(a, f.name), getattr(b, f.name), equal_nan=True), f.name


def _cw_rk4(s, f_total, w, m, dt, n=100):
    """Independent reference: RK4 of x'' = 2w z' + fx/m, z'' = -2w x' + 3w^2 z + fz/m."""
    def rhs(y):
        return np.array([y[2], y[3], 2 * w * y[3] + f_total[0] / m, -2 * w * y[2] + 3 * w**2 * y[1] + f_total[1] / m])
    h = dt / n
    for _ in range(n):
        k1 = rhs(s)
        k2 = rhs(s + h / 2 * k1)
        k3 = rhs(s + h / 2 * k2)
        k4 = rhs(s + h * k3)
        s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return s


def test_constant_line_force_is_recovered_on_the_cw_model():
    """Thrust and a constant line force on a point mass at B (d = 0); orbit rate 100x the LEO value so the CW
    terms matter; perfect navigation: the force estimate converges to the true force."""
    w, m, dt = 0.1, Params.m_B, 0.1
    cfg = EstimatorConfig(cb_offset_m=0.0, omega_radps=w, position_std_m=1e-4, velocity_std_mps=1e-5)
    est = LineForceEstimator(cfg)
    f_line, s = np.array([-0.04, 0.025]), np.array([50.0, -20.0, 1.0, -0.5])
    thrust = [0.0, 0.0, 0.0]
    for k in range(300):
        t = k * dt
        out = est.step(t, NavReading(t, s[:2], s[2:], 0.0, 0.0), DeployerReading(t, 60.0, 0.0, 0.0), thrust)
        thrust = [0.05 * np.sin(0.3 * t), 0.03 * np.cos(0.2 * t), 0.0]  # F_B in the body = orbital frame (phi 0)
        s = _cw_rk4(s, np.array(thrust[:2]) + f_line, w, m, dt)
    assert np.allclose(out.force_C, f_line, atol=2e-4)


def test_force_step_is_followed_within_two_seconds():
    cfg = EstimatorConfig(cb_offset_m=0.0)
    est = LineForceEstimator(cfg)
    s, out, t90 = np.array([100.0, -50.0, 1.0, 0.0]), [], None
    for k in range(300):
        t = k * 0.1
        f = np.array([0.1 if t >= 10.0 else 0.0, 0.0])
        o = est.step(t, NavReading(t, s[:2], s[2:], 0.0, 0.0), DeployerReading(t, 100.0, 0.0, 0.0), [0, 0, 0])
        if t90 is None and t >= 10.0 and o.force_C[0] >= 0.09:
            t90 = t - 10.0
        s = _cw_rk4(s, f, cfg.omega_radps, cfg.mass_kg, 0.1, n=10)
    assert t90 is not None and t90 <= 2.0  # measured 1.2 s at force_psd 1e-4 N^2/s


@pytest.mark.parametrize("kwargs, word", [
    ({"mass_kg": 0.0}, "mass_kg"), ({"force_psd": 0.0}, "force_psd"), ({"period_s": -0.1}, "period_s"),
    ({"position_std_m": -1.0}, "position_std_m"), ({"tension_pseudo_std_N": float("nan")}, "tension_pseudo"),
    ({"max_latency_periods": 2.5}, "max_latency"), ({"max_latency_periods": 5000}, "max_latency"),
    ({"inertia_kgm2": -0.1}, "inertia"), ({"omega_radps": True}, "omega")])
def test_bad_config_is_refused_with_the_reason(kwargs, word):
    with pytest.raises(ModelError, match=word):
        EstimatorConfig(**kwargs)


def _nav(t):
    return NavReading(t, [10.0, 0.0], [1.0, 0.0], 0.0, 0.0), DeployerReading(t, 10.0, 1.0, 0.0)


@pytest.mark.parametrize("calls, word", [
    ([(0.05, 0.05)], "not on the control grid"),
    ([(0.0, 0.0), (0.1, 0.2)], "future"),
    ([(0.0, 0.0), (0.2, 0.2)], "does not follow"),
    ([(k * 0.1, 0.0) for k in range(6)], "older than max_latency_periods"),
])
def test_bad_timing_is_refused(calls, word):
    est = LineForceEstimator(EstimatorConfig(max_latency_periods=4))
    with pytest.raises(ModelError, match=word):
        for t, t_nav in calls:
            est.step(t, _nav(t_nav)[0], _nav(t)[1], [0.0, 0.0, 0.0])


@pytest.mark.parametrize("thrust", [[0.0, 0.0], [0.0, float("nan"), 0.0], "x"])
def test_bad_thrust_is_refused(thrust):
    est = LineForceEstimator()
    est.step(0.0, *_nav(0.0), [0.0, 0.0, 0.0])
    with pytest.raises((ModelError, ValueError), match="thrust"):
        est.step(0.1, *_nav(0.1), thrust)


@pytest.mark.parametrize("change, word", [
    ({"r_C": [1.0, float("nan")]}, "r_C"), ({"force_C": [0.0]}, "force_C"),
    ({"force_C_cov": [[1.0, 0.5], [0.0, 1.0]]}, "force_C_cov"), ({"l0": float("inf")}, "l0"),
    ({"t_s": "0"}, "t_s")])
def test_approach_inputs_refuse_bad_values(change, word):
    good = dict(t_s=0.0, r_C=[1.0, 2.0], v_C=[0.0, 0.0], phi=0.0, phi_dot=0.0, l0=3.0, l0_dot=0.0, tension_P=0.0,
                force_C=[0.0, 0.0], force_C_cov=np.eye(2))
    ApproachInputs(**good)
    with pytest.raises(ValueError, match=word):
        ApproachInputs(**{**good, **change})
