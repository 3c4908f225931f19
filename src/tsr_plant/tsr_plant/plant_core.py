"""The simulated plant without ROS: configuration, input saturation, stepping, simulated time."""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from . import model, scenario
from .integrator import INTEGRATORS, Stepper, tether_force_evaluator

TIMING_MODES = ("lockstep", "free")


@dataclasses.dataclass(frozen=True)
class PlantConfig:
    """Everything the plant needs; defaults are the chapter's scenario. SI units."""

    variant: str = "coupled"
    params: model.Params = dataclasses.field(default_factory=model.Params)
    control_period_s: float = 0.1
    substeps: int = 10
    integrator: str = "rk4"
    limits: scenario.InputLimits = scenario.PLANT_LIMITS
    initial_state: tuple = tuple(scenario.initial_state())
    end_time_s: float = 300.0  # 0: run until stopped
    timing_mode: str = "lockstep"
    real_time_factor: float = 1.0  # free mode; 0: as fast as possible
    lockstep_timeout_s: float = 1.0  # wall time to wait for a command before holding the last one

    def __post_init__(self):
        model.check_variant(self.variant)
        if self.integrator not in INTEGRATORS:
            raise model.ModelError(f"integrator {self.integrator!r} not in {INTEGRATORS}")
        if self.timing_mode not in TIMING_MODES:
            raise model.ModelError(f"timing_mode {self.timing_mode!r} not in {TIMING_MODES}")
        checks = [
            (self.control_period_s > 0 and math.isfinite(self.control_period_s), "control_period_s must be > 0"),
            (int(self.substeps) >= 1, "substeps must be >= 1"),
            (self.end_time_s >= 0 and math.isfinite(self.end_time_s), "end_time_s must be >= 0 (0: no end)"),
            (self.real_time_factor >= 0 and math.isfinite(self.real_time_factor), "real_time_factor must be >= 0"),
            (self.lockstep_timeout_s > 0, "lockstep_timeout_s must be > 0"),
        ]
        for ok, reason in checks:
            if not ok:
                raise model.ModelError(reason)
        x0 = np.asarray(self.initial_state, dtype=float)
        if x0.shape != (6,) or not np.all(np.isfinite(x0)):
            raise model.ModelError(f"initial_state must be 6 finite numbers, got {self.initial_state}")
        if x0[0] <= 0:
            raise model.ModelError(f"initial tether length {x0[0]} m must be > 0")

    @property
    def period_ns(self) -> int:
        return int(round(self.control_period_s * 1e9))


class Plant:
    """Holds x(t) on the grid t_k = k * control_period and advances it under saturated inputs."""

    def __init__(self, config: PlantConfig):
        self.config = config
        self._stepper = Stepper(config.variant, config.params, config.control_period_s, config.substeps,
                                config.integrator)
        self.x = np.asarray(config.initial_state, dtype=float).copy()
        self.k = 0
        self.saturated_steps = np.zeros(4, dtype=int)
        self.tension = math.nan  # tether tension at C at the start of the last period [N]
        self.min_tension = math.inf
        self.slack_steps = 0  # periods that began with tension < 0 (the straight-tether model is violated)
        self._tether_force = tether_force_evaluator(config.variant, config.params)
        self._lower, self._upper = config.limits.lower, config.limits.upper

    @property
    def t_ns(self) -> int:
        return self.k * self.config.period_ns

    @property
    def t(self) -> float:
        return self.t_ns * 1e-9

    @property
    def finished(self) -> bool:
        end = self.config.end_time_s
        return end > 0 and self.t_ns >= int(round(end * 1e9))

    def saturate(self, u) -> tuple[np.ndarray, np.ndarray]:
        """Clip u to the plant limits; returns (applied u, mask of saturated channels)."""
        u = np.asarray(u, dtype=float)
        applied = np.clip(u, self._lower, self._upper)
        return applied, applied != u

    def advance(self, u) -> tuple[np.ndarray, np.ndarray]:
        """One control period under u (saturated first); returns (applied u, saturation mask)."""
        applied, mask = self.saturate(u)
        self.saturated_steps += mask
        self.tension = self._tether_force(self.x, applied)[0]
        self.min_tension = min(self.min_tension, self.tension)
        self.slack_steps += self.tension < 0
        x_next = self._stepper.step(self.x, applied)
        if not np.all(np.isfinite(x_next)):
            raise FloatingPointError(f"integration diverged at t={self.t:.3f} s from x={self.x.tolist()}")
        self.x = x_next
        self.k += 1
        return applied, mask
