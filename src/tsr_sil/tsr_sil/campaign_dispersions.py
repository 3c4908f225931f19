"""Campaign dispersions: the dispersible quantities (name, unit, domain), the distributions and the draws.

Run i draws its values from numpy SeedSequence(master seed, spawn_key=(i,)) (one stream per dispersion name),
so any run can be replayed alone. Pure numpy, no ROS.
"""
from __future__ import annotations

import dataclasses
import math
import zlib

import numpy as np


class CampaignError(ValueError):
    """Bad campaign input; the message names the problem (exit code 2)."""


# ============================================================================ dispersible quantities
@dataclasses.dataclass(frozen=True)
class Quantity:
    name: str
    param: str | None  # plant-node parameter it sets (None: derived, see assemble)
    index: int | None  # element of an array parameter
    unit: str
    doc: str
    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False  # domain excludes lo
    integer: bool = False
    choices: tuple | None = None  # categorical


_INF = math.inf
_CH = ("l", "l_dot", "theta", "theta_dot", "phi", "phi_dot")
_CH_UNITS = ("m", "m/s", "rad", "rad/s", "rad", "rad/s")
QUANTITIES: dict[str, Quantity] = {q.name: q for q in [
    Quantity("l0", "initial_length_m", None, "m", "initial tether length (before the chapter deviation)", 0.0, 1e6,
             True),
    Quantity("l_dot0", "initial_deploy_rate_mps", None, "m/s", "initial deploy rate", -100.0, 100.0),
    Quantity("theta0", "initial_theta_rad", None, "rad", "initial tether angle (before the chapter deviation)",
             -math.pi, math.pi),
    Quantity("theta_dot0", "initial_theta_rate_radps", None, "rad/s", "initial tether angle rate", -1.0, 1.0),
    Quantity("phi0", "initial_phi_rad", None, "rad", "initial attitude", -math.pi, math.pi),
    Quantity("phi_dot0", "initial_phi_rate_radps", None, "rad/s", "initial attitude rate", -10.0, 10.0),
    Quantity("m_B", "m_B", None, "kg", "robot mass (plant; the controller keeps the nominal)", 0.0, 1e4, True),
    Quantity("I_B", "I_B", None, "kg m^2", "robot inertia (plant)", 0.0, 1e4, True),
    Quantity("mu", "mu", None, "kg/m", "tether line density (plant)", 0.0, 1.0),
    Quantity("d", "d", None, "m", "|CB| (plant)", 0.0, 10.0, True),
    Quantity("EA", "tether_EA_N", None, "N", "tether axial stiffness (truth plant `beads`)", 0.0, _INF, True),
    Quantity("alpha", "tether_damping_s", None, "s", "tether damping time constant (truth plant `beads`)", 0.0,
             _INF),
    Quantity("thrust_scale_F_Bx", "actuator_thrust_scale", 0, "-", "F_Bx thrust magnitude scale", 0.0, 10.0),
    Quantity("thrust_scale_F_Bz", "actuator_thrust_scale", 1, "-", "F_Bz thrust magnitude scale", 0.0, 10.0),
    Quantity("thrust_scale_F_M", "actuator_thrust_scale", 2, "-", "F_M thrust magnitude scale", 0.0, 10.0),
    Quantity("misalignment_F_Bx", "actuator_misalignment_rad", 0, "rad", "F_Bx direction error in the body plane",
             -math.pi / 2, math.pi / 2),
    Quantity("misalignment_F_Bz", "actuator_misalignment_rad", 1, "rad", "F_Bz direction error in the body plane",
             -math.pi / 2, math.pi / 2),
    Quantity("deploy_accel_scale", "deploy_accel_scale", None, "-", "deployer acceleration scale", 0.0, 10.0),
    Quantity("deploy_accel_bias", "deploy_accel_bias_mps2", None, "m/s^2", "deployer acceleration offset", -1.0, 1.0),
    *[Quantity(f"sensor_noise_{c}", "sensor_noise_std", i, u, f"1-sigma white noise on {c}", 0.0, _INF)
      for i, (c, u) in enumerate(zip(_CH, _CH_UNITS))],
    *[Quantity(f"sensor_bias_{c}", "sensor_bias", i, u, f"constant bias on {c}") for i, (c, u) in
      enumerate(zip(_CH, _CH_UNITS))],
    Quantity("sensor_latency", "sensor_latency_periods", None, "periods", "measurement latency", 0, 1000,
             integer=True),
    Quantity("fault_thruster", "fault_thruster", None, "-", "thruster with a fault (none: no fault)",
             choices=("none", "F_Bx", "F_Bz", "F_M")),
    Quantity("fault_mode", "fault_mode", None, "-", "scale (output x value) or stuck (output = value N)",
             choices=("none", "scale", "stuck")),
    Quantity("fault_value", "fault_value", None, "- or N", "fault scale factor or stuck thrust", -10.0, 10.0),
    Quantity("fault_start_s", "fault_start_s", None, "s", "fault window start", 0.0, 1e7),
    Quantity("fault_duration_s", None, None, "s", "fault window length (fault_end_s = start + duration)", 0.0, 1e7),
    Quantity("command_drop", "command_drop_probability", None, "-", "probability that a command is lost", 0.0, 1.0),
]}
DISTRIBUTIONS = ("normal", "uniform", "fixed", "choice")
NORMAL_SIGMAS = 5.0  # a normal must keep mean +- 5 sigma inside the quantity's domain


@dataclasses.dataclass(frozen=True)
class Dispersion:
    name: str
    dist: str
    a: object = None  # normal: mean; uniform: low; fixed: value; choice: values
    b: object = None  # normal: std; uniform: high; choice: weights

    def describe(self) -> str:
        if self.dist == "normal":
            return f"normal(mean={self.a:g}, std={self.b:g})"
        if self.dist == "uniform":
            return f"uniform({self.a:g}, {self.b:g})"
        if self.dist == "fixed":
            return f"fixed({self.a})"
        return f"choice({list(self.a)})"

    def sample(self, rng: np.random.Generator, q: Quantity):
        if self.dist == "fixed":
            return self.a
        if self.dist == "choice":
            i = int(rng.choice(len(self.a), p=self.b))
            return self.a[i]
        if self.dist == "normal":
            v = float(rng.normal(self.a, self.b))
        elif q.integer:
            return int(rng.integers(int(self.a), int(self.b), endpoint=True))
        else:
            v = float(rng.uniform(self.a, self.b))
        return int(round(v)) if q.integer else v


def _num(name, key, v) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise CampaignError(f"dispersion {name}: {key}={v!r} must be a finite number")
    return float(v)


def _in_domain(q: Quantity, v) -> bool:
    if q.choices is not None:
        return v in q.choices
    if q.lo_open:
        return q.lo < v <= q.hi
    return q.lo <= v <= q.hi


def _domain_text(q: Quantity) -> str:
    if q.choices is not None:
        return f"one of {list(q.choices)}"
    left = "(" if q.lo_open else "["
    return f"in {left}{q.lo:g}, {q.hi:g}]"


def parse_dispersion(name: str, spec) -> Dispersion:
    if name not in QUANTITIES:
        raise CampaignError(f"unknown dispersion {name!r} (known: {', '.join(QUANTITIES)})")
    q = QUANTITIES[name]
    if not isinstance(spec, dict):
        spec = {"dist": "fixed", "value": spec}
    spec = dict(spec)
    dist = spec.pop("dist", None)
    if dist not in DISTRIBUTIONS:
        raise CampaignError(f"dispersion {name}: dist={dist!r} must be one of {list(DISTRIBUTIONS)}")
    keys = {"normal": ("mean", "std"), "uniform": ("low", "high"), "fixed": ("value",),
            "choice": ("values", "weights")}[dist]
    extra = sorted(set(spec) - set(keys))
    if extra:
        raise CampaignError(f"dispersion {name}: unknown key(s) {extra} for dist {dist} (expected {list(keys)})")
    missing = [k for k in keys if k not in spec and k != "weights"]
    if missing:
        raise CampaignError(f"dispersion {name}: dist {dist} needs {missing}")
    if q.choices is not None and dist in ("normal", "uniform"):
        raise CampaignError(f"dispersion {name} is categorical ({list(q.choices)}): use fixed or choice")
    if dist == "fixed":
        v = spec["value"]
        if q.choices is None:
            v = _num(name, "value", v)
            if q.integer:
                if v != int(v):
                    raise CampaignError(f"dispersion {name}: value={v} must be a whole number of {q.unit}")
                v = int(v)
        if not _in_domain(q, v):
            raise CampaignError(f"dispersion {name}: fixed value {v!r} is outside its domain ({_domain_text(q)})")
        return Dispersion(name, "fixed", v)
    if dist == "choice":
        values = spec["values"]
        if not isinstance(values, list) or not values:
            raise CampaignError(f"dispersion {name}: choice needs a non-empty list of values")
        if q.choices is None:
            values = [_num(name, "values[]", v) for v in values]
            if q.integer:
                values = [int(v) for v in values]
        bad = [v for v in values if not _in_domain(q, v)]
        if bad:
            raise CampaignError(f"dispersion {name}: choice value(s) {bad} outside its domain ({_domain_text(q)})")
        w = spec.get("weights")
        if w is None:
            w = [1.0] * len(values)
        if not isinstance(w, list) or len(w) != len(values):
            raise CampaignError(f"dispersion {name}: weights must be a list as long as values ({len(values)})")
        w = [_num(name, "weights[]", v) for v in w]
        if any(v < 0 for v in w) or sum(w) <= 0:
            raise CampaignError(f"dispersion {name}: weights must be >= 0 with a positive sum")
        total = sum(w)
        return Dispersion(name, "choice", tuple(values), tuple(v / total for v in w))
    if dist == "normal":
        mean, std = _num(name, "mean", spec["mean"]), _num(name, "std", spec["std"])
        if std < 0:
            raise CampaignError(f"dispersion {name}: negative std={std:g}")
        lo, hi = mean - NORMAL_SIGMAS * std, mean + NORMAL_SIGMAS * std
        if q.lo_open and lo <= q.lo:
            raise CampaignError(f"dispersion {name}: normal(mean={mean:g}, std={std:g}) puts mass at or below "
                                f"{q.lo:g} (mean - {NORMAL_SIGMAS:g} std = {lo:g}); {name} must be > {q.lo:g}")
        if lo < q.lo or hi > q.hi:
            raise CampaignError(f"dispersion {name}: normal(mean={mean:g}, std={std:g}) reaches [{lo:g}, {hi:g}] "
                                f"within {NORMAL_SIGMAS:g} std, outside its domain ({_domain_text(q)})")
        return Dispersion(name, "normal", mean, std)
    low, high = _num(name, "low", spec["low"]), _num(name, "high", spec["high"])
    if high < low:
        raise CampaignError(f"dispersion {name}: uniform low={low:g} > high={high:g}")
    if q.lo_open and low <= q.lo:
        raise CampaignError(f"dispersion {name}: uniform({low:g}, {high:g}) puts mass at or below {q.lo:g}; "
                            f"{name} must be > {q.lo:g}")
    if not (_in_domain(q, low) and _in_domain(q, high)):
        raise CampaignError(f"dispersion {name}: uniform({low:g}, {high:g}) outside its domain ({_domain_text(q)})")
    if q.integer and (low != int(low) or high != int(high)):
        raise CampaignError(f"dispersion {name}: uniform bounds must be whole numbers of {q.unit}")
    return Dispersion(name, "uniform", low, high)



def nominal_value(d: Dispersion):
    if d.dist == "normal":
        return d.a
    if d.dist == "uniform":
        return (d.a + d.b) / 2
    if d.dist == "fixed":
        return d.a
    return d.a[0]



# ============================================================================ draws
def run_seed(master: int, run_id: int) -> int:
    """The seed of run `run_id` (numpy SeedSequence(master, spawn_key=(run_id,)), 63 bits)."""
    ss = np.random.SeedSequence(master, spawn_key=(run_id,))
    return int(ss.generate_state(1, np.uint64)[0]) >> 1


def sample_run(c, run_id: int) -> tuple[int, dict]:
    """(run seed, dispersed values by name) of one run; each dispersion has its own stream."""
    seed = run_seed(c.seed, run_id)
    values = {}
    for d in c.dispersions:
        rng = np.random.default_rng([seed, zlib.crc32(d.name.encode())])
        values[d.name] = d.sample(rng, QUANTITIES[d.name])
    return seed, values

