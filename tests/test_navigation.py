"""Relative-navigation and deployer sensor: ideal = truth bit for bit (beads and straight plants), stamped
latency, seeded and independent streams, noise statistics, bad configuration and input refused."""
import numpy as np
import pytest

from tsr_plant.beads import TetherConfig
from tsr_plant.model import ModelError, point_C, velocity_C
from tsr_plant.navigation import (DEPLOYER_CHANNELS, NAV_CHANNELS, TYPICAL_DEPLOYER_NOISE_STD, TYPICAL_NAV_NOISE_STD,
                                  DeployerReading, NavReading, NavSensor, NavSensorConfig, line_force_at_C,
                                  truth_from_plant)
from tsr_plant.plant_core import Plant, PlantConfig

U = np.array([-0.05, 0.05, -0.02, 0.01])


def _same(a: NavReading, b: NavReading) -> bool:
    return a.t_s == b.t_s and np.array_equal(a.vector(), b.vector())


@pytest.mark.parametrize("variant", ["beads", "coupled"])
def test_ideal_sensor_is_the_truth_bit_for_bit(variant):
    plant = Plant(PlantConfig(variant=variant, tether=TetherConfig(n_beads=10), end_time_s=0.0))
    sensor = NavSensor()
    for _ in range(300):  # 30 s: 300 m paid out, the beads plant splits its first bead (2 L_nom = 257 m)
        nav_true, dep_true = truth_from_plant(plant)
        nav, dep = sensor.measure_plant(plant)
        assert _same(nav, nav_true) and dep == dep_true
        if variant == "beads":
            b = plant.beads
            assert np.array_equal(nav.r_C, b.r_c) and np.array_equal(nav.v_C, b.v_c)
            assert (nav.phi, nav.phi_dot, dep.l0, dep.l0_dot, dep.tension_P) == \
                (b.phi, b.phi_dot, b.paid_out_length, b.l0_dot, b.tension[0])
        else:
            assert np.array_equal(nav.r_C, point_C(plant.x)) and np.array_equal(nav.v_C, velocity_C(plant.x))
            assert (dep.l0, dep.l0_dot) == (plant.x[0], plant.x[1])
            assert dep.tension_P == plant.tether_state()["tension_P_N"]
        plant.advance(U)
    if variant == "beads":
        assert plant.beads.k >= 1


def test_velocity_C_is_the_derivative_of_point_C():
    x = np.array([800.0, 3.0, 0.4, 0.002, 0.1, 0.0])
    h = 1e-4
    xp, xm = x.copy(), x.copy()
    xp[[0, 2]] += h * x[[1, 3]]
    xm[[0, 2]] -= h * x[[1, 3]]
    assert np.allclose((point_C(xp) - point_C(xm)) / (2 * h), velocity_C(x), rtol=1e-7)


def test_beads_truth_line_force_points_from_C_along_the_last_segment():
    plant = Plant(PlantConfig(variant="beads", tether=TetherConfig(n_beads=10), end_time_s=0.0))
    for _ in range(100):
        plant.advance(np.array([-0.2, 0.0, 0.0, 0.0]))  # the reel brakes: the line drags the robot
    b = plant.beads
    f = line_force_at_C(b)
    assert np.hypot(*f) == pytest.approx(b.tension[-1], rel=1e-12) and b.tension[-1] > 0
    assert float(f @ (b.points()[-2] - b.r_c)) > 0


def _stream(n=40):
    return [(NavReading(0.1 * k, [1.0 + k, -2.0 * k], [10.0, -0.5], 1e-3 * k, 1e-3),
             DeployerReading(0.1 * k, 1.0 + 10.0 * k, 10.0, 0.01 * k)) for k in range(n)]


@pytest.mark.parametrize("nav_lat, dep_lat", [(1, 0), (3, 2), (0, 4)])
def test_latency_delays_by_whole_periods_and_keeps_the_sample_time(nav_lat, dep_lat):
    s = NavSensor(NavSensorConfig(nav_latency_periods=nav_lat, deployer_latency_periods=dep_lat))
    stream = _stream()
    out = [s.measure(n, d) for n, d in stream]
    for k, (nav, dep) in enumerate(out):
        assert _same(nav, stream[max(k - nav_lat, 0)][0])  # the first sample until the queue fills
        assert dep == stream[max(k - dep_lat, 0)][1]


def test_seeded_runs_repeat_and_the_two_streams_are_independent():
    noisy = dict(nav_noise_std=TYPICAL_NAV_NOISE_STD, deployer_noise_std=TYPICAL_DEPLOYER_NOISE_STD, seed=5)
    a = [NavSensor(NavSensorConfig(**noisy)).measure(n, d) for n, d in _stream(1)]
    s1, s2 = NavSensor(NavSensorConfig(**noisy)), NavSensor(NavSensorConfig(**noisy))
    quiet_dep = NavSensor(NavSensorConfig(nav_noise_std=TYPICAL_NAV_NOISE_STD, seed=5))
    other = NavSensor(NavSensorConfig(**{**noisy, "seed": 6}))
    for k, (n, d) in enumerate(_stream()):
        m1, m2, m3, m4 = s1.measure(n, d), s2.measure(n, d), quiet_dep.measure(n, d), other.measure(n, d)
        assert _same(m1[0], m2[0]) and m1[1] == m2[1]
        assert _same(m1[0], m3[0])  # the deployer's noise draws do not shift the navigation noise
        assert not _same(m1[0], m4[0])
        if k == 0:
            assert _same(m1[0], a[0][0])


def test_noise_and_bias_statistics():
    nav_std, nav_bias = np.array(TYPICAL_NAV_NOISE_STD), np.array([0.5, -0.2, 0.01, 0.0, 1e-3, -1e-4])
    dep_std, dep_bias = np.array(TYPICAL_DEPLOYER_NOISE_STD), np.array([0.1, 0.0, -0.003])
    s = NavSensor(NavSensorConfig(nav_noise_std=tuple(nav_std), nav_bias=tuple(nav_bias),
                                  deployer_noise_std=tuple(dep_std), deployer_bias=tuple(dep_bias), seed=2))
    n, d = _stream(1)[0]
    out = [s.measure(n, d) for _ in range(20000)]
    e_nav = np.array([m.vector() - n.vector() for m, _ in out])
    e_dep = np.array([m.vector() - d.vector() for _, m in out])
    for err, std, bias in ((e_nav, nav_std, nav_bias), (e_dep, dep_std, dep_bias)):
        assert np.allclose(err.mean(axis=0), bias, atol=4 * std / np.sqrt(20000) + 1e-12)
        assert np.allclose(err.std(axis=0), std, rtol=0.03)


@pytest.mark.parametrize("kwargs, word", [
    ({"nav_noise_std": -1.0}, "nav_noise_std"), ({"nav_noise_std": (0.1,) * 5}, "nav_noise_std"),
    ({"deployer_noise_std": (0.1,) * 6}, "deployer_noise_std"), ({"nav_bias": float("nan")}, "nav_bias"),
    ({"deployer_bias": float("inf")}, "deployer_bias"), ({"nav_latency_periods": -1}, "latency"),
    ({"deployer_latency_periods": 0.5}, "latency"), ({"seed": -1}, "seed")])
def test_bad_config_is_refused_with_the_reason(kwargs, word):
    with pytest.raises(ModelError, match=word):
        NavSensorConfig(**kwargs)


@pytest.mark.parametrize("make, word", [
    (lambda: NavReading(0.0, [1.0, float("nan")], [0.0, 0.0], 0.0, 0.0), "r_C"),
    (lambda: NavReading(0.0, [1.0, 2.0], [0.0, 0.0, 0.0], 0.0, 0.0), "v_C"),
    (lambda: NavReading(0.0, [1.0, 2.0], [0.0, 0.0], float("inf"), 0.0), "phi"),
    (lambda: DeployerReading(0.0, 1.0, float("nan"), 0.0), "l0_dot"),
    (lambda: NavReading.from_vector(0.0, np.zeros(5)), "nav vector")])
def test_bad_readings_are_refused(make, word):
    with pytest.raises(ModelError, match=word):
        make()


def test_channel_names_match_the_vectors():
    n, d = _stream(1)[0]
    assert len(n.vector()) == len(NAV_CHANNELS) and len(d.vector()) == len(DEPLOYER_CHANNELS)
