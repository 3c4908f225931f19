"""Relative-navigation and deployer sensors: what a real robot measures, sampled from the plant's truth.

Navigation (NAV_CHANNELS): position r_C and velocity v_C of the attachment point C relative to the
platform P in the orbital frame (x along-track, z toward Earth) [m, m/s], robot attitude phi and its
rate [rad, rad/s].  Deployer (DEPLOYER_CHANNELS): paid-out unstrained length l0 [m], its rate l0_dot
[m/s] and the line tension at the reel T_P [N] (what the plant publishes on /tsr/deployer/state).

Each channel gets a constant bias and white Gaussian noise drawn when the sample is taken; each of the
two sensors delivers its sample a whole number of control periods late, stamped with the time it was
taken (t_s), so a consumer knows how old it is.  Seeded: one numpy SeedSequence(seed) spawns a PCG64
stream per sensor (the draws of one never shift the other's).  With zero noise, bias and latency the
readings are the truth bit for bit.

Truth (`truth_from_plant`): on the beads plant from BeadsTether (r_c, v_c, phi, phi_dot, paid-out
length, l0_dot, tension of the reel segment); on the straight-tether plants from the 6-state x through
model.point_C / velocity_C, and paid-out length = |PC|, rate = l_dot, T_P from Plant.tether_state().
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from .model import ModelError, point_C, velocity_C
from .sensors import NoisyDelayedChannels, channel_values, check_latency, check_seed

NAV_CHANNELS = ("x_C", "z_C", "vx_C", "vz_C", "phi", "phi_dot")  # [m, m, m/s, m/s, rad, rad/s]
DEPLOYER_CHANNELS = ("l0", "l0_dot", "tension_P")  # [m, m/s, N]

# Representative 1-sigma figures (not defaults: the default sensor is ideal). Position and velocity match
# the polar sensor of the chapter campaign at 1.4 km (2e-5 rad line of sight = 2.8 cm, 2e-6 rad/s = 2.8 mm/s);
# attitude as a star tracker and gyro; deployer: encoder, its rate, a 5 mN load cell at the reel.
TYPICAL_NAV_NOISE_STD = (0.03, 0.03, 0.003, 0.003, 5e-4, 1e-4)
TYPICAL_DEPLOYER_NOISE_STD = (0.01, 0.002, 0.005)


def _finite(value, shape, what: str) -> np.ndarray:
    arr = np.array(value, dtype=float)
    if arr.shape != shape:
        raise ModelError(f"{what} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ModelError(f"{what} must be finite, got {arr.tolist()}")
    return arr


@dataclasses.dataclass(frozen=True)
class NavReading:
    """Relative navigation of C: sampled at t_s [s]; r_C [m], v_C [m/s] in the orbital frame; phi [rad],
    phi_dot [rad/s]."""

    t_s: float
    r_C: np.ndarray
    v_C: np.ndarray
    phi: float
    phi_dot: float

    def __post_init__(self):
        object.__setattr__(self, "r_C", _finite(self.r_C, (2,), "nav r_C"))
        object.__setattr__(self, "v_C", _finite(self.v_C, (2,), "nav v_C"))
        for name in ("t_s", "phi", "phi_dot"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating)) or not math.isfinite(v):
                raise ModelError(f"nav {name}={v!r} must be a finite number")
            object.__setattr__(self, name, float(v))

    def vector(self) -> np.ndarray:
        """In NAV_CHANNELS order."""
        return np.concatenate([self.r_C, self.v_C, [self.phi, self.phi_dot]])

    @classmethod
    def from_vector(cls, t_s: float, y) -> "NavReading":
        y = _finite(y, (len(NAV_CHANNELS),), "nav vector")
        return cls(t_s, y[0:2], y[2:4], float(y[4]), float(y[5]))


@dataclasses.dataclass(frozen=True)
class DeployerReading:
    """The deployer at t_s [s]: paid-out length l0 [m] >= 0, rate l0_dot [m/s], reel tension tension_P [N]."""

    t_s: float
    l0: float
    l0_dot: float
    tension_P: float

    def __post_init__(self):
        for name in ("t_s", "l0", "l0_dot", "tension_P"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating)) or not math.isfinite(v):
                raise ModelError(f"deployer {name}={v!r} must be a finite number")
            object.__setattr__(self, name, float(v))

    def vector(self) -> np.ndarray:
        return np.array([self.l0, self.l0_dot, self.tension_P])

    @classmethod
    def from_vector(cls, t_s: float, y) -> "DeployerReading":
        y = _finite(y, (len(DEPLOYER_CHANNELS),), "deployer vector")
        return cls(t_s, float(y[0]), float(y[1]), float(y[2]))


def truth_from_beads(beads, t_s: float) -> tuple[NavReading, DeployerReading]:
    """True readings of a tsr_plant.beads.BeadsTether at simulated time t_s."""
    nav = NavReading(t_s, beads.r_c, beads.v_c, beads.phi, beads.phi_dot)
    return nav, DeployerReading(t_s, beads.paid_out_length, beads.l0_dot, float(beads.tension[0]))


def truth_from_x6(x, t_s: float, tension_P: float) -> tuple[NavReading, DeployerReading]:
    """True readings of a straight-tether state x = [l, l_dot, theta, theta_dot, phi, phi_dot]
    (paid-out length = |PC| = l, its rate l_dot; tension_P as the plant reports it)."""
    x = _finite(x, (6,), "state x")
    nav = NavReading(t_s, point_C(x), velocity_C(x), float(x[4]), float(x[5]))
    return nav, DeployerReading(t_s, float(x[0]), float(x[1]), tension_P)


def truth_from_plant(plant) -> tuple[NavReading, DeployerReading]:
    """True readings of a tsr_plant.plant_core.Plant at its current time (beads or straight variants)."""
    if plant.beads is not None:
        return truth_from_beads(plant.beads, plant.t)
    return truth_from_x6(plant.x, plant.t, plant.tether_state()["tension_P_N"])


@dataclasses.dataclass(frozen=True)
class NavSensorConfig:
    """Noise, bias (per channel, SI units of NAV_CHANNELS / DEPLOYER_CHANNELS), latency [control periods]
    of the navigation sensor and of the deployer; one seed for both. Default: ideal (the truth)."""

    nav_noise_std: tuple = (0.0,) * len(NAV_CHANNELS)  # 1-sigma white noise
    nav_bias: tuple = (0.0,) * len(NAV_CHANNELS)  # constant offset
    nav_latency_periods: int = 0
    deployer_noise_std: tuple = (0.0,) * len(DEPLOYER_CHANNELS)
    deployer_bias: tuple = (0.0,) * len(DEPLOYER_CHANNELS)
    deployer_latency_periods: int = 0
    seed: int = 0

    def __post_init__(self):
        for prefix, names in (("nav", NAV_CHANNELS), ("deployer", DEPLOYER_CHANNELS)):
            std = channel_values(getattr(self, f"{prefix}_noise_std"), names, f"{prefix}_noise_std")
            if any(s < 0 for s in std):
                raise ModelError(f"sensor {prefix}_noise_std must be >= 0, got {std}")
            object.__setattr__(self, f"{prefix}_noise_std", std)
            object.__setattr__(self, f"{prefix}_bias", channel_values(getattr(self, f"{prefix}_bias"), names,
                                                                      f"{prefix}_bias"))
            name = f"{prefix}_latency_periods"
            object.__setattr__(self, name, check_latency(getattr(self, name), f"sensor {name}"))
        object.__setattr__(self, "seed", check_seed(self.seed))

    @property
    def ideal(self) -> bool:
        return not any(self.nav_noise_std + self.nav_bias + self.deployer_noise_std + self.deployer_bias) \
            and self.nav_latency_periods == 0 and self.deployer_latency_periods == 0


class NavSensor:
    """Call `measure(nav_truth, deployer_truth)` (or `measure_plant(plant)`) once per control period, in
    time order; returns the (NavReading, DeployerReading) delivered now, each stamped with its sample time."""

    def __init__(self, config: NavSensorConfig | None = None):
        self.config = cfg = config or NavSensorConfig()
        nav_seq, dep_seq = np.random.SeedSequence(cfg.seed).spawn(2)
        self._nav = NoisyDelayedChannels(cfg.nav_noise_std, cfg.nav_bias, cfg.nav_latency_periods,
                                         np.random.Generator(np.random.PCG64(nav_seq)), "nav sensor")
        self._dep = NoisyDelayedChannels(cfg.deployer_noise_std, cfg.deployer_bias, cfg.deployer_latency_periods,
                                         np.random.Generator(np.random.PCG64(dep_seq)), "deployer sensor")

    def measure(self, nav_truth: NavReading, deployer_truth: DeployerReading) -> tuple[NavReading, DeployerReading]:
        y_nav, t_nav = self._nav.measure_tagged(nav_truth.vector(), nav_truth.t_s)
        y_dep, t_dep = self._dep.measure_tagged(deployer_truth.vector(), deployer_truth.t_s)
        return NavReading.from_vector(t_nav, y_nav), DeployerReading.from_vector(t_dep, y_dep)

    def measure_plant(self, plant) -> tuple[NavReading, DeployerReading]:
        return self.measure(*truth_from_plant(plant))


def line_force_at_C(beads) -> np.ndarray:
    """Truth, for metrics only: the force of the line on the robot at C [N], (x, z) = tension of the last
    segment (beads.tension[-1], its last integration substep) along that segment, from C toward the next
    node (the oldest bead, or P when no bead exists)."""
    pts = beads.points()
    tau = pts[-2] - pts[-1]
    return float(beads.tension[-1]) * tau / float(np.hypot(*tau))
