"""Sensors between plant and controller: what the controller receives is a measurement.

The measured quantities are the controller's state vector [l, l_dot, theta, theta_dot, phi, phi_dot]:
range |PC| and line-of-sight angle of C seen from P with their rates, and the robot attitude with its
rate. Each channel gets a constant bias and Gaussian white noise (drawn when the sample is taken), and
the whole measurement arrives `latency_periods` control periods late. Until that many samples exist
the oldest one (the initial state) is repeated. Seeded (numpy PCG64), so runs are reproducible; with
zero noise, zero bias and zero latency the measurement is the true state, bit for bit.

`channel_values`, `check_latency`, `check_seed` and `NoisyDelayedChannels` are the reusable parts
(tsr_plant.navigation builds its relative-navigation and deployer sensors from them).
"""
from __future__ import annotations

import collections
import dataclasses
import math

import numpy as np

from .model import STATE_NAMES, ModelError

MAX_LATENCY_PERIODS = 1000
N_CHANNELS = len(STATE_NAMES)


def channel_values(value, names, what: str) -> tuple[float, ...]:
    """One finite float per channel in `names`; a single number applies to every channel."""
    n = len(names)
    if isinstance(value, (int, float)):
        value = (float(value),) * n
    values = tuple(float(v) for v in value)
    if len(values) != n:
        raise ModelError(f"sensor {what} needs {n} values ({', '.join(names)}), got {len(values)}")
    if not all(math.isfinite(v) for v in values):
        raise ModelError(f"sensor {what} must be finite, got {values}")
    return values


def _six(value, what: str) -> tuple[float, ...]:
    return channel_values(value, STATE_NAMES, what)


def check_latency(latency_periods, what: str = "sensor latency_periods") -> int:
    """A whole number of control periods in [0, MAX_LATENCY_PERIODS]."""
    if isinstance(latency_periods, bool) or int(latency_periods) != latency_periods:
        raise ModelError(f"{what}={latency_periods!r} must be a whole number of periods")
    if not 0 <= int(latency_periods) <= MAX_LATENCY_PERIODS:
        raise ModelError(f"{what}={latency_periods} must be in [0, {MAX_LATENCY_PERIODS}]")
    return int(latency_periods)


def check_seed(seed, what: str = "sensor seed") -> int:
    if isinstance(seed, bool) or int(seed) != seed or seed < 0:
        raise ModelError(f"{what}={seed!r} must be an integer >= 0")
    return int(seed)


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
        object.__setattr__(self, "latency_periods", check_latency(self.latency_periods))
        check_seed(self.seed)

    @property
    def ideal(self) -> bool:
        return self.latency_periods == 0 and not any(self.noise_std) and not any(self.bias)


class NoisyDelayedChannels:
    """n channels with constant bias, white Gaussian noise from `rng` and a delay of whole periods.

    Call `measure(y_true)` once per period, in time order; it returns the sample taken `latency_periods`
    calls ago (the first sample until that many exist). Zero noise and bias: the input, bit for bit."""

    def __init__(self, noise_std, bias, latency_periods: int, rng: np.random.Generator, what: str = "sensor"):
        self._std = np.array(noise_std, dtype=float)
        self._bias = np.array(bias, dtype=float)
        self.n = self._std.size
        self._rng, self._what = rng, what
        self._noisy = bool(self._std.any())
        self._offset = bool(self._bias.any())
        self._queue: collections.deque = collections.deque(maxlen=int(latency_periods) + 1)

    def sample(self, y_true) -> np.ndarray:
        """The measurement of y_true taken now (bias and noise, no delay)."""
        y = np.array(y_true, dtype=float)
        if y.shape != (self.n,):
            raise ModelError(f"{self._what} input must have {self.n} values, got shape {y.shape}")
        if self._offset:
            y += self._bias
        if self._noisy:
            y += self._std * self._rng.standard_normal(self.n)
        return y

    def measure(self, y_true) -> np.ndarray:
        """The measurement delivered this period: the sample taken latency_periods periods ago."""
        return self.measure_tagged(y_true, None)[0]

    def measure_tagged(self, y_true, tag) -> tuple[np.ndarray, object]:
        """As `measure`, with the tag (e.g. the sample time) given with that sample."""
        self._queue.append((self.sample(y_true), tag))
        y, t = self._queue[0]
        return y.copy(), t


class Sensor(NoisyDelayedChannels):
    """Call `measure(x_true)` once per control period, in time order."""

    def __init__(self, config: SensorConfig | None = None):
        self.config = config or SensorConfig()
        super().__init__(self.config.noise_std, self.config.bias, self.config.latency_periods,
                         np.random.Generator(np.random.PCG64(self.config.seed)), "sensor")
