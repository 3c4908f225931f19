"""Sensor model: ideal = truth, seeded reproducibility, exact latency, noise statistics, bad input."""
import numpy as np
import pytest

from tsr_plant.model import ModelError
from tsr_plant.sensors import Sensor, SensorConfig


def truth_stream(n=200):
    t = np.arange(n) * 0.1
    return np.stack([1 + 10 * t, 10 + 0 * t, 0.01 * np.sin(t), 0.01 * np.cos(t), 1e-3 * t, 1e-3 + 0 * t], axis=1)


def test_ideal_sensor_is_the_truth_bit_for_bit():
    s = Sensor(SensorConfig())
    xs = truth_stream()
    assert all(np.array_equal(s.measure(x), x) for x in xs)


def test_seeded_runs_are_identical_and_seeds_differ():
    cfg = SensorConfig(noise_std=(0.1, 0.01, 1e-3, 1e-4, 1e-3, 1e-4), bias=0.5, seed=7)
    a = [Sensor(cfg).measure(x) for x in truth_stream()[:1]]
    s1, s2, s3 = Sensor(cfg), Sensor(cfg), Sensor(SensorConfig(noise_std=cfg.noise_std, bias=0.5, seed=8))
    m1 = np.array([s1.measure(x) for x in truth_stream()])
    m2 = np.array([s2.measure(x) for x in truth_stream()])
    m3 = np.array([s3.measure(x) for x in truth_stream()])
    assert np.array_equal(m1, m2) and np.array_equal(m1[0], a[0])
    assert not np.array_equal(m1, m3)


@pytest.mark.parametrize("k", [1, 3, 10])
def test_latency_delays_by_exactly_k_periods(k):
    xs = truth_stream()
    s = Sensor(SensorConfig(latency_periods=k))
    m = np.array([s.measure(x) for x in xs])
    assert np.array_equal(m[k:], xs[:-k])
    assert np.array_equal(m[:k], np.repeat(xs[:1], k, axis=0))  # the initial sample until the queue fills


def test_noise_and_bias_statistics():
    std = np.array([0.2, 0.02, 2e-3, 2e-4, 1e-3, 1e-4])
    bias = np.array([1.0, -0.1, 0.01, 0.0, -0.002, 0.0])
    s = Sensor(SensorConfig(noise_std=tuple(std), bias=tuple(bias), seed=3))
    x = truth_stream(1)[0]
    err = np.array([s.measure(x) - x for _ in range(20000)])
    assert np.allclose(err.mean(axis=0), bias, atol=4 * std / np.sqrt(20000) + 1e-15)
    assert np.allclose(err.std(axis=0), std, rtol=0.03)


@pytest.mark.parametrize("kwargs, word", [
    ({"noise_std": -1.0}, "noise_std"), ({"noise_std": (0.1,) * 5}, "noise_std"), ({"bias": float("nan")}, "bias"),
    ({"latency_periods": -1}, "latency"), ({"latency_periods": 1.5}, "latency"), ({"latency_periods": 10**6}, "latency"),
    ({"seed": -3}, "seed")])
def test_bad_sensor_config_is_refused_with_the_reason(kwargs, word):
    with pytest.raises(ModelError, match=word):
        SensorConfig(**kwargs)


def test_wrong_length_input_is_refused():
    with pytest.raises(ModelError, match="6 values"):
        Sensor().measure(np.zeros(5))
