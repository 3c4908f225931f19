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
_NAV = ("x_C", "z_C", "vx_C", "vz_C", "phi", "phi_dot")  # tsr_plant.navigation.NAV_CHANNELS
_NAV_UNITS = ("m", "m", "m/s", "m/s", "rad", "rad/s")
_DEP = ("l0", "l0_dot", "tension_P")  # tsr_plant.navigation.DEPLOYER_CHANNELS
_DEP_UNITS = ("m", "m/s", "N")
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
    # relative-navigation and deployer sensor (tsr_plant.navigation), read by the approaches (tether-aware ...)
    *[Quantity(f"nav_noise_{c}", "nav_noise_std", i, u, f"navigation: 1-sigma white noise on {c}", 0.0, _INF)
      for i, (c, u) in enumerate(zip(_NAV, _NAV_UNITS))],
    *[Quantity(f"nav_bias_{c}", "nav_bias", i, u, f"navigation: constant bias on {c}") for i, (c, u) in
      enumerate(zip(_NAV, _NAV_UNITS))],
    Quantity("nav_latency", "nav_latency_periods", None, "periods", "navigation latency", 0, 1000, integer=True),
    *[Quantity(f"deployer_noise_{c}", "deployer_noise_std", i, u, f"deployer: 1-sigma white noise on {c}", 0.0,
               _INF) for i, (c, u) in enumerate(zip(_DEP, _DEP_UNITS))],
    *[Quantity(f"deployer_bias_{c}", "deployer_bias", i, u, f"deployer: constant bias on {c}") for i, (c, u) in
      enumerate(zip(_DEP, _DEP_UNITS))],
    Quantity("deployer_latency", "deployer_latency_periods", None, "periods", "deployer latency", 0, 1000,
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
DISTRIBUTIONS = ("normal", "uniform", "fixed", "choice", "truncnormal", "lognormal")
NORMAL_SIGMAS = 5.0  # a normal must keep mean +- 5 sigma inside the quantity's domain


@dataclasses.dataclass(frozen=True)
class Dispersion:
    name: str
    dist: str
    a: object = None  # normal, truncnormal: mean; uniform: low; fixed: value; choice: values; lognormal: median
    b: object = None  # normal, truncnormal: std; uniform: high; choice: weights; lognormal: sigma of ln
    c: object = None  # truncnormal: (low, high)

    def describe(self) -> str:
        if self.dist == "normal":
            return f"normal(mean={self.a:g}, std={self.b:g})"
        if self.dist == "uniform":
            return f"uniform({self.a:g}, {self.b:g})"
        if self.dist == "fixed":
            return f"fixed({self.a})"
        if self.dist == "truncnormal":
            return f"truncnormal(mean={self.a:g}, std={self.b:g}, low={self.c[0]:g}, high={self.c[1]:g})"
        if self.dist == "lognormal":
            return f"lognormal(median={self.a:g}, sigma={self.b:g})"
        return f"choice({list(self.a)})"

    def sample(self, rng: np.random.Generator, q: Quantity):
        if self.dist == "fixed":
            return self.a
        if self.dist == "choice":
            i = int(rng.choice(len(self.a), p=self.b))
            return self.a[i]
        if self.dist == "normal":
            v = float(rng.normal(self.a, self.b))
        elif self.dist == "truncnormal":  # inverse CDF between the bounds: exact, one uniform per draw
            from scipy.special import ndtr, ndtri
            lo, hi = ndtr((self.c[0] - self.a) / self.b), ndtr((self.c[1] - self.a) / self.b)
            v = float(min(max(self.a + self.b * ndtri(lo + (hi - lo) * rng.uniform()), self.c[0]), self.c[1]))
        elif self.dist == "lognormal":
            v = float(self.a * math.exp(self.b * rng.standard_normal()))
        elif q.integer:
            return int(rng.integers(int(self.a), int(self.b), endpoint=True))
        else:
            v = float(rng.uniform(self.a, self.b))
        return int(round(v)) if q.integer else v


def _show(v) -> str:
    """A value for a message, cut short (a message never expands a large value)."""
    text = repr(v)
    return text if len(text) <= 60 else text[:57] + "..."


def _num(name, key, v) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise CampaignError(f"dispersion {name}: {key}={_show(v)} must be a finite number")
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
        raise CampaignError(f"dispersion {name}: dist={_show(dist)} must be one of {list(DISTRIBUTIONS)}")
    keys = {"normal": ("mean", "std"), "uniform": ("low", "high"), "fixed": ("value",),
            "choice": ("values", "weights"), "truncnormal": ("mean", "std", "low", "high"),
            "lognormal": ("median", "sigma")}[dist]
    extra = sorted(set(spec) - set(keys))
    if extra:
        raise CampaignError(f"dispersion {name}: unknown key(s) {extra} for dist {dist} (expected {list(keys)})")
    missing = [k for k in keys if k not in spec and k != "weights"]
    if missing:
        raise CampaignError(f"dispersion {name}: dist {dist} needs {missing}")
    if q.choices is not None and dist not in ("fixed", "choice"):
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
            raise CampaignError(f"dispersion {name}: fixed value {_show(v)} is outside its domain ({_domain_text(q)})")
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
            raise CampaignError(f"dispersion {name}: choice value(s) {_show(bad)} outside its domain ({_domain_text(q)})")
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
    if q.integer and dist in ("truncnormal", "lognormal"):
        raise CampaignError(f"dispersion {name} is a whole number of {q.unit}: use uniform, choice or fixed")
    if dist == "truncnormal":
        mean, std = _num(name, "mean", spec["mean"]), _num(name, "std", spec["std"])
        low, high = _num(name, "low", spec["low"]), _num(name, "high", spec["high"])
        if not std > 0 or not low < high:
            raise CampaignError(f"dispersion {name}: truncnormal needs std > 0 and low < high")
        if not (_in_domain(q, low) and _in_domain(q, high)):
            raise CampaignError(f"dispersion {name}: truncnormal bounds [{low:g}, {high:g}] outside its domain "
                                f"({_domain_text(q)})")
        if not low - 5 * std <= mean <= high + 5 * std:
            raise CampaignError(f"dispersion {name}: truncnormal mean {mean:g} more than 5 std outside [low, high]")
        return Dispersion(name, "truncnormal", mean, std, (low, high))
    if dist == "lognormal":
        median, sigma = _num(name, "median", spec["median"]), _num(name, "sigma", spec["sigma"])
        if not median > 0 or sigma < 0:
            raise CampaignError(f"dispersion {name}: lognormal needs median > 0 and sigma >= 0")
        lo, hi = median * math.exp(-NORMAL_SIGMAS * sigma), median * math.exp(NORMAL_SIGMAS * sigma)
        if q.lo < 0 or not (_in_domain(q, lo) and _in_domain(q, hi)):
            raise CampaignError(f"dispersion {name}: lognormal(median={median:g}, sigma={sigma:g}) reaches "
                                f"[{lo:g}, {hi:g}] within {NORMAL_SIGMAS:g} sigma, outside its domain "
                                f"({_domain_text(q)})")
        return Dispersion(name, "lognormal", median, sigma)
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
    if d.dist == "normal" or d.dist == "lognormal":  # the mean; the median
        return d.a
    if d.dist == "truncnormal":
        return min(max(d.a, d.c[0]), d.c[1])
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
    """(run seed, dispersed values by name) of one run; each dispersion has its own stream, a group of
    correlated normals one stream for the group. In a sweep, run id = point * runs_per_point + k: the draws are
    those of k (common random numbers at every point) and the swept quantities take the point's values."""
    point, k = divmod(run_id, c.runs_per_point) if c.sweep else (0, run_id)
    seed = run_seed(c.seed, k)
    values = {}
    for d in c.dispersions:
        rng = np.random.default_rng([seed, zlib.crc32(d.name.encode())])
        values[d.name] = d.sample(rng, QUANTITIES[d.name])
    for names, chol in c.correlations:
        rng = np.random.default_rng([seed, zlib.crc32(("correlated:" + ",".join(names)).encode())])
        z = np.asarray(chol) @ rng.standard_normal(len(names))
        by_name = {d.name: d for d in c.dispersions}
        for name, zi in zip(names, z):
            values[name] = float(by_name[name].a + by_name[name].b * zi)
    for name, value in sweep_point(c.sweep, point).items():
        values[name] = value
    return seed, values


def sweep_point(sweep, point: int) -> dict:
    """The swept values of sweep point `point` (the first swept quantity varies slowest)."""
    values, rest = {}, point
    sizes = [len(v) for _, v in sweep]
    for (name, vals), i in zip(sweep, range(len(sweep))):
        stride = int(np.prod(sizes[i + 1:])) if i + 1 < len(sizes) else 1
        idx, rest = divmod(rest, stride)
        values[name] = vals[idx]
    return values


def parse_correlations(spec, dispersions) -> tuple:
    """`correlations: [{names: [a, b], matrix: [[1, r], [r, 1]]}, ...]` over normal dispersions: ((names,
    Cholesky factor as nested tuples), ...)."""
    if spec is None:
        return ()
    if isinstance(spec, dict):
        spec = [spec]
    if not isinstance(spec, list):
        raise CampaignError("correlations must be a list of {names: [...], matrix: [[...]]}")
    by_name = {d.name: d for d in dispersions}
    out, used = [], set()
    for block in spec:
        if not isinstance(block, dict) or set(block) != {"names", "matrix"}:
            raise CampaignError("each correlations entry is {names: [a, b, ...], matrix: [[1, r, ...], ...]}")
        names, m = block["names"], block["matrix"]
        if not isinstance(names, list) or len(names) < 2 or any(not isinstance(x, str) for x in names):
            raise CampaignError("correlations names: a list of two or more dispersion names")
        for x in names:
            if x not in by_name or by_name[x].dist != "normal":
                raise CampaignError(f"correlations: {_show(x)} must be a dispersion with dist normal")
            if x in used:
                raise CampaignError(f"correlations: {x} in two groups")
            used.add(x)
        k = len(names)
        if (not isinstance(m, list) or len(m) != k or any(not isinstance(r, list) or len(r) != k for r in m)):
            raise CampaignError(f"correlations {names}: matrix must be {k} x {k}")
        r = np.array([[_num("correlations", "matrix[]", v) for v in row] for row in m])
        if not np.allclose(r, r.T) or not np.allclose(np.diag(r), 1.0) or np.abs(r).max() > 1:
            raise CampaignError(f"correlations {names}: matrix must be symmetric with a unit diagonal, |r| <= 1")
        try:
            chol = np.linalg.cholesky(r)
        except np.linalg.LinAlgError:
            raise CampaignError(f"correlations {names}: matrix is not positive definite") from None
        out.append((tuple(names), tuple(tuple(float(v) for v in row) for row in chol)))
    return tuple(out)


MAX_SWEEP_POINTS = 10_000


def parse_sweep(spec, dispersions) -> tuple:
    """`sweep: {name: [v1, v2, ...]}` or `{name: {grid: [low, high, n]}}`, one or two quantities: ((name,
    values), ...). A swept quantity is not also a dispersion."""
    if spec is None:
        return ()
    if not isinstance(spec, dict) or not 1 <= len(spec) <= 2:
        raise CampaignError("sweep must map one or two quantity names to a list of values or {grid: [low, high, n]}")
    out = []
    for name, vals in spec.items():
        if not isinstance(name, str) or name not in QUANTITIES:
            raise CampaignError(f"sweep: unknown quantity {_show(name)}")
        if name in {d.name for d in dispersions}:
            raise CampaignError(f"sweep: {name} is also a dispersion (sweep it or disperse it)")
        if isinstance(vals, dict):
            if set(vals) != {"grid"} or not isinstance(vals["grid"], list) or len(vals["grid"]) != 3:
                raise CampaignError(f"sweep {name}: {{grid: [low, high, n]}}")
            lo, hi = _num(name, "grid low", vals["grid"][0]), _num(name, "grid high", vals["grid"][1])
            npts = vals["grid"][2]
            if isinstance(npts, bool) or not isinstance(npts, int) or not 2 <= npts <= MAX_SWEEP_POINTS:
                raise CampaignError(f"sweep {name}: grid n={_show(npts)} must be an integer in 2..{MAX_SWEEP_POINTS}")
            vals = [float(v) for v in np.linspace(lo, hi, npts)]
        if not isinstance(vals, list) or not vals:
            raise CampaignError(f"sweep {name}: a non-empty list of values or {{grid: [low, high, n]}}")
        parsed = [parse_dispersion(name, {"dist": "fixed", "value": v}).a for v in vals]
        if len(set(parsed)) != len(parsed):
            raise CampaignError(f"sweep {name}: repeated values")
        out.append((name, tuple(parsed)))
    if int(np.prod([len(v) for _, v in out])) > MAX_SWEEP_POINTS:
        raise CampaignError(f"sweep: more than {MAX_SWEEP_POINTS} points")
    return tuple(out)

