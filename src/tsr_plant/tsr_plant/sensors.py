"""Sensors between plant and controller: what the controller receives is a measurement.

The measured quantities are the controller's state vector [l, l_dot, theta, theta_dot, phi, phi_dot]:
range |PC| and line-of-sight angle of C seen from P with their rates, and the robot attitude with its
rate. Each channel gets a constant bias and Gaussian white noise (drawn when the sample is taken), and
the whole measurement arrives `latency_periods` control periods late. Until that many samples exist
the oldest one (the initial state) is repeated. Seeded (numpy PCG64), so runs are reproducible; with
zero noise, zero bias and zero latency the measurement is the true state, bit for bit.
"""
from __future__ import annotations

import collections
import dataclasses
import math

import numpy as np

from .model import STATE_NAMES, ModelError

MAX_LATENCY_PERIODS = 1000
N_CHANNELS = len(STATE_NAMES)


def _six(value, what: str) -> tuple[float, ...]:
    if isinstance(value, (int, float)):
        value = (float(value),) * N_CHANNELS
    values = tuple(float(v) for v in value)
    if len(values) != N_CHANNELS:
        raise ModelError(f"sensor {what} needs {N_CHANNELS} values ({', '.join(STATE_NAMES)}), got {len(values)}")
    if not all(math.isfinite(v) for v in values):
        raise ModelError(f"sensor {what} must be finite, got {values}")
    return values


@dataclasses.dataclass(frozen=True)
class SensorConfig:
    """Per channel in STATE_NAMES order, SI units [m, m/s, rad, rad/s, rad, rad/s]."""

    noise_std: tuple = (0.0,) * N_CHANNELS  # 1-sigma white noise
    bias: tuple = (0.0,) * N_CHANNELS  # constant offset
    latency_periods: int = 0  # whole control periods between sampling and delivery
    seed: int = 0

    def __post_init__(self):
        object.__setattr__(self, "noise_std", _six(self.noise_std, "noise_std"))
        object.__setattr__(self, "bias", _six(self.bias, "bias"))
        if any(s < 0 for s in self.noise_std):
            raise ModelError(f"sensor noise_std must be >= 0, got {self.noise_std}")
        if isinstance(self.latency_periods, bool) or int(self.latency_periods) != self.latency_periods:
            raise ModelError(f"sensor latency_periods={self.latency_periods!r} must be a whole number of periods")
        if not 0 <= int(self.latency_periods) <= MAX_LATENCY_PERIODS:
            raise ModelError(f"sensor latency_periods={self.latency_periods} must be in [0, {MAX_LATENCY_PERIODS}]")
        object.__setattr__(self, "latency_periods", int(self.latency_periods))
        if isinstance(self.seed, bool) or int(self.seed) != self.seed or self.seed < 0:
            raise ModelError(f"sensor seed={self.seed!r} must be an integer >= 0")

    @property
    def ideal(self) -> bool:
        return self.latency_periods == 0 and not any(self.noise_std) and not any(self.bias)


class Sensor:
    """Call `measure(x_true)` once per control period, in time order."""

    def __init__(self, config: SensorConfig | None = None):
        self.config = config or SensorConfig()
        self._rng = np.random.Generator(np.random.PCG64(self.config.seed))
        self._std = np.array(self.config.noise_std)
        self._bias = np.array(self.config.bias)
        self._noisy = bool(self._std.any())
        self._offset = bool(self._bias.any())
        self._queue: collections.deque = collections.deque(maxlen=self.config.latency_periods + 1)

    def sample(self, x_true) -> np.ndarray:
        """The measurement of x_true taken now (bias and noise, no delay)."""
        y = np.array(x_true, dtype=float)
        if y.shape != (N_CHANNELS,):
            raise ModelError(f"sensor input must have {N_CHANNELS} values, got shape {y.shape}")
        if self._offset:
            y += self._bias
        if self._noisy:
            y += self._std * self._rng.standard_normal(N_CHANNELS)
        return y

    def measure(self, x_true) -> np.ndarray:
        """The measurement delivered this period: the sample taken latency_periods periods ago."""
        self._queue.append(self.sample(x_true))
        return self._queue[0].copy()
