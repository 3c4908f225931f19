"""The simulated plant without ROS: configuration, input saturation, stepping, simulated time."""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from . import model, scenario
from .beads import BeadsTether, TetherConfig
from .integrator import INTEGRATORS, Stepper, tether_force_evaluator

TIMING_MODES = ("lockstep", "free")
# lockstep without the awaited command for lockstep_timeout_s: fail the run, or (fault injection) hold the last one
LOCKSTEP_TIMEOUT_ACTIONS = ("fail", "hold")
# straight-tether design models, plus the lumped-mass truth plant (tsr_plant.beads, docs/truth_plant.md)
PLANT_VARIANTS = model.VARIANTS + ("beads",)


@dataclasses.dataclass(frozen=True)
class PlantConfig:
    """Everything the plant needs; defaults are the chapter's scenario. SI units."""

    variant: str = "coupled"
    params: model.Params = dataclasses.field(default_factory=model.Params)
    control_period_s: float = scenario.CONTROL_PERIOD_S
    substeps: int = 10
    integrator: str = "rk4"
    limits: scenario.InputLimits = scenario.PLANT_LIMITS
    initial_state: tuple = tuple(scenario.initial_state())
    end_time_s: float = 300.0  # 0: run until stopped
    timing_mode: str = "lockstep"
    real_time_factor: float = 1.0  # free mode; 0: as fast as possible
    lockstep_timeout_s: float = 60.0  # wall time without the awaited command before the timeout action
    lockstep_timeout_action: str = "fail"  # fail: the run ends "stalled"; hold: step with the held command
    tether: TetherConfig = dataclasses.field(default_factory=TetherConfig)  # variant "beads" only

    def __post_init__(self):
        if self.variant not in PLANT_VARIANTS:
            raise model.ModelError(f"unknown model variant {self.variant!r}; choose one of {PLANT_VARIANTS}")
        if not isinstance(self.tether, TetherConfig):
            raise model.ModelError(f"tether must be a TetherConfig, got {type(self.tether).__name__}")
        if self.integrator not in INTEGRATORS:
            raise model.ModelError(f"integrator {self.integrator!r} not in {INTEGRATORS}")
        if self.timing_mode not in TIMING_MODES:
            raise model.ModelError(f"timing_mode {self.timing_mode!r} not in {TIMING_MODES}")
        if self.lockstep_timeout_action not in LOCKSTEP_TIMEOUT_ACTIONS:
            raise model.ModelError(f"lockstep_timeout_action {self.lockstep_timeout_action!r} not in "
                                   f"{LOCKSTEP_TIMEOUT_ACTIONS}")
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
        if self.variant == "beads" and x0[1] < 0:
            raise model.ModelError(f"initial deploy rate {x0[1]} m/s must be >= 0 for the beads plant "
                                   "(a passive deployer pays out but cannot reel in)")

    @property
    def period_ns(self) -> int:
        return int(round(self.control_period_s * 1e9))


class Plant:
    """Holds x(t) on the grid t_k = k * control_period and advances it under saturated inputs."""

    def __init__(self, config: PlantConfig):
        self.config = config
        self.x = np.asarray(config.initial_state, dtype=float).copy()
        self.k = 0
        self.saturated_steps = np.zeros(4, dtype=int)
        self.tension = math.nan  # tether tension at C at the start of the last period [N]
        self.min_tension = math.inf
        self.slack_steps = 0  # straight: periods that began with tension < 0; beads: periods with a slack segment
        self._lower, self._upper = config.limits.lower, config.limits.upper
        self._u_last = np.zeros(4)
        self.beads: BeadsTether | None = None
        self.tether_stats: dict | None = None  # beads: run extremes of tension at C and P and of the bow
        if config.variant == "beads":
            self._stepper = None
            self._tether_force = None
            self.beads = BeadsTether(config.tether, config.params, config.control_period_s, self.x)
            self.x = self.beads.x6()
            inf = math.inf
            self.tether_stats = {"min_tension_C_N": inf, "max_tension_C_N": -inf, "min_tension_P_N": inf,
                                 "max_tension_P_N": -inf, "max_substep_tension_C_N": -inf,
                                 "max_substep_tension_P_N": -inf, "max_bow_m": 0.0, "max_bow_time_s": 0.0,
                                 "max_bow_chord_m": float(np.hypot(*self.beads.r_c))}
        else:
            self._stepper = Stepper(config.variant, config.params, config.control_period_s, config.substeps,
                                    config.integrator)
            self._tether_force = tether_force_evaluator(config.variant, config.params)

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
        self._u_last = applied
        if self.beads is not None:
            return self._advance_beads(applied, mask)
        self.tension = self._tether_force(self.x, applied)[0]
        self.min_tension = min(self.min_tension, self.tension)
        self.slack_steps += self.tension < 0
        x_next = self._stepper.step(self.x, applied)
        if not np.all(np.isfinite(x_next)):
            raise FloatingPointError(f"integration diverged at t={self.t:.3f} s from x={self.x.tolist()}")
        self.x = x_next
        self.k += 1
        return applied, mask

    def _advance_beads(self, applied, mask):
        if not np.all(np.isfinite(applied)):
            raise FloatingPointError(f"integration diverged at t={self.t:.3f} s: non-finite input {applied.tolist()}")
        try:
            with np.errstate(all="raise"):
                self.beads.step(applied)
                x_next = self.beads.x6()
        except (FloatingPointError, ZeroDivisionError, ValueError, RuntimeError) as exc:
            raise FloatingPointError(f"integration diverged at t={self.t:.3f} s from x={self.x.tolist()}: {exc}") \
                from None
        if not np.all(np.isfinite(x_next)):
            raise FloatingPointError(f"integration diverged at t={self.t:.3f} s from x={self.x.tolist()}")
        self.x = x_next
        self.tension = float(self.beads.tension[-1])
        self.min_tension = min(self.min_tension, float(self.beads.tension_min[-1]))
        self.slack_steps += bool(np.any(self.beads.tension_min <= 0))
        self.k += 1
        self._accumulate_tether_stats()
        return applied, mask

    def _accumulate_tether_stats(self) -> None:
        """Run extremes of the beads tether, sampled at the end of every control period."""
        st, b = self.tether_stats, self.beads
        t_c, t_p, bow = float(b.tension[-1]), float(b.tension[0]), b.max_bow()
        st["min_tension_C_N"] = min(st["min_tension_C_N"], t_c)
        st["max_tension_C_N"] = max(st["max_tension_C_N"], t_c)
        st["min_tension_P_N"] = min(st["min_tension_P_N"], t_p)
        st["max_tension_P_N"] = max(st["max_tension_P_N"], t_p)
        # peaks over every integrator substep (snap loads shorter than a period)
        st["max_substep_tension_C_N"] = max(st["max_substep_tension_C_N"], float(b.tension_max[-1]))
        st["max_substep_tension_P_N"] = max(st["max_substep_tension_P_N"], float(b.tension_max[0]))
        if bow > st["max_bow_m"]:
            st["max_bow_m"], st["max_bow_time_s"] = bow, self.t
            st["max_bow_chord_m"] = float(np.hypot(*b.r_c))

    # --- tether reports (every variant) ---------------------------------------------------------
    def tether_state(self) -> dict:
        """Tether report: tension at C and P [N], paid-out length and rate, max bow, slack, ...

        beads: from the lumped-mass state (tensions of the last integration step).  Straight variants:
        tension at C from `model.tether_force` (state and last applied input), tension just outside P
        from the straight tether's radial equation, paid-out = |PC|, bow 0, slack = tension at C < 0."""
        if self.beads is not None:
            return self.beads.state_report()
        x, u = self.x, self._u_last
        t_c = self._tether_force(x, u)[0]
        mu = 0.0 if self.config.variant == "rod" else self.config.params.mu
        w = self.config.params.omega
        l, th, th_dot = x[0], x[2], x[3]
        t_p = t_c - mu * (u[0] * l - (th_dot**2 - 2 * w * th_dot + 3 * w**2 * math.sin(th) ** 2) * l**2 / 2)
        return {"tension_C_N": float(t_c), "tension_P_N": float(t_p), "min_tension_N": float(min(t_c, t_p)),
                "max_tension_N": float(max(t_c, t_p)), "paid_out_length_m": float(l),
                "paid_out_rate_mps": float(x[1]), "chord_length_m": float(l), "max_bow_m": 0.0,
                "slack": bool(t_c < 0), "slack_segments": int(t_c < 0), "max_strain": 0.0,
                "n_beads_active": 0, "tether_mass_kg": float(mu * l)}

    def tether_points(self) -> np.ndarray:
        """(M, 2) x, z of P, beads (P outward), C in the orbital frame [m]; straight variants: P and C."""
        if self.beads is not None:
            return self.beads.points()
        return np.vstack([np.zeros(2), model.point_C(self.x)])
