"""`tsr-campaign`: Monte Carlo dispersion campaigns on the fast core loop, run on Dask.

    tsr-campaign FILE.yaml [--runs N] [--workers N] [--scheduler ADDR] [--out DIR] [--resume] [--json]
    tsr-campaign replay RUN_ID [--out DIR | --campaign FILE.yaml] --bag run.mcap [--json]
    tsr-campaign report results.parquet [--out DIR] [--tolerance M] [--json]

A campaign file (YAML, schema in docs/campaign.md) names the scenario, the plant model, the controller, N
runs, a master seed and the dispersions. Run i draws its values from numpy SeedSequence(master seed,
spawn_key=(i,)) (one stream per dispersion name), so any run can be replayed alone. Planning is done once
in the client on the nominal configuration (the planner never sees the dispersions) and the plan is
broadcast to the workers. Results: one Parquet row per run in DIR/results.parquet/ (a directory of parts
written as runs finish; a killed campaign loses only the runs in flight; --resume skips finished run ids).
Exit status: 0 done, 1 campaign finished with runtime errors outside the runs, 2 bad input (one-line
reason, nothing written), 130 interrupted (finished runs kept).
"""
from __future__ import annotations

import argparse

from tsr_msgs_py.cli_checks import OneLineParser  # errors: one stderr line, exit 2
import dataclasses
import json
import math
import os
import signal
import sys
import time
import zlib
from pathlib import Path

import numpy as np

SCHEMA_VERSION = 1
DEFAULT_OUT_ROOT = Path("build/campaign")
RESULTS_DIR = "results.parquet"
CONTROLLER_KINDS = ("coordinated", "traditional", "open-loop", "attitude-only")
SCHEDULES = ("scheduled", "constant")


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


# ============================================================================ the campaign file
@dataclasses.dataclass(frozen=True)
class Campaign:
    name: str
    runs: int
    seed: int
    deviation: bool
    plant_model: str
    rate_hz: float
    plant_params: dict
    plan_model: str
    tf_s: float | None
    min_tension_N: float | None
    controller: str
    schedule: str
    controller_params: dict
    capture_tolerance_m: float
    end_time_s: float | None
    dispersions: tuple  # of Dispersion, in file order
    source: str  # the YAML text

    @property
    def dispersed(self) -> list[str]:
        return [d.name for d in self.dispersions]

    def identity(self) -> dict:
        """What must match for --resume (everything but runs)."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name not in ("runs", "source")}
        d["dispersions"] = [dataclasses.asdict(x) for x in self.dispersions]
        return json.loads(json.dumps(d, default=list))

    def to_payload(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_payload(cls, p: dict) -> "Campaign":
        p = dict(p)
        p["dispersions"] = tuple(Dispersion(**d) if isinstance(d, dict) else d for d in p["dispersions"])
        return cls(**p)


_TOP_KEYS = {"name", "scenario", "deviation", "runs", "seed", "plant", "planner", "controller", "dispersions",
             "capture_tolerance_m", "end_time_s", "schema"}


def _section(data: dict, key: str, allowed: set) -> dict:
    sec = data.get(key) or {}
    if not isinstance(sec, dict):
        raise CampaignError(f"'{key}' must be a mapping")
    extra = sorted(set(sec) - allowed)
    if extra:
        raise CampaignError(f"unknown key(s) {extra} in '{key}' (allowed: {sorted(allowed)})")
    return sec


def plant_variants() -> tuple:
    from tsr_plant import model, plant_core
    return tuple(getattr(plant_core, "PLANT_VARIANTS", model.VARIANTS))


def load_campaign(path, runs_override: int | None = None) -> Campaign:
    import yaml

    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise CampaignError(f"cannot read campaign file {path}: {exc.strerror or exc}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise CampaignError(f"campaign file {path} is not valid YAML: {str(exc).splitlines()[0]}") from None
    return parse_campaign(data, text, default_name=path.stem, runs_override=runs_override)


def parse_campaign(data, text: str = "", default_name: str = "campaign", runs_override: int | None = None) -> Campaign:
    from tsr_plant import model

    if not isinstance(data, dict):
        raise CampaignError("campaign file must be a YAML mapping")
    extra = sorted(set(data) - _TOP_KEYS)
    if extra:
        raise CampaignError(f"unknown key(s) {extra} in the campaign file (allowed: {sorted(_TOP_KEYS)})")
    if data.get("scenario", "chapter") != "chapter":
        raise CampaignError(f"scenario={data.get('scenario')!r}: only 'chapter' is available")
    runs = data.get("runs", 100) if runs_override is None else runs_override
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise CampaignError(f"runs={runs!r} must be an integer N >= 1")
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise CampaignError(f"seed={seed!r} must be an integer >= 0")
    plant = _section(data, "plant", {"model", "rate_hz", "params"})
    planner = _section(data, "planner", {"model", "tf_s", "min_tension_N"})
    ctrl = _section(data, "controller", {"kind", "schedule", "params"})
    variant = plant.get("model", "coupled")
    if variant not in plant_variants():
        raise CampaignError(f"plant model {variant!r} is not available in this build (known: {list(plant_variants())})")
    plan_model = planner.get("model", "coupled")
    if plan_model not in model.VARIANTS:
        raise CampaignError(f"planner model {plan_model!r} not in {list(model.VARIANTS)}")
    rate = plant.get("rate_hz", 10.0)
    if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not (0 < rate <= 1000):
        raise CampaignError(f"plant.rate_hz={rate!r} must be in (0, 1000]")
    kind, schedule = ctrl.get("kind", "coordinated"), ctrl.get("schedule", "scheduled")
    if kind not in CONTROLLER_KINDS:
        raise CampaignError(f"controller.kind={kind!r} not in {list(CONTROLLER_KINDS)}")
    if schedule not in SCHEDULES:
        raise CampaignError(f"controller.schedule={schedule!r} not in {list(SCHEDULES)}")
    tol = data.get("capture_tolerance_m", 0.5)
    if isinstance(tol, bool) or not isinstance(tol, (int, float)) or not tol > 0:
        raise CampaignError(f"capture_tolerance_m={tol!r} must be > 0")
    end = data.get("end_time_s")
    if end is not None and (isinstance(end, bool) or not isinstance(end, (int, float)) or not end > 0):
        raise CampaignError(f"end_time_s={end!r} must be > 0 (or null: the plan's t_f)")
    for key in ("tf_s", "min_tension_N"):
        v = planner.get(key)
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)):
            raise CampaignError(f"planner.{key}={v!r} must be a number or null")
    disp = data.get("dispersions") or {}
    if not isinstance(disp, dict):
        raise CampaignError("'dispersions' must be a mapping of quantity name to distribution")
    dispersions = tuple(parse_dispersion(str(k), v) for k, v in disp.items())
    plant_params = dict(plant.get("params") or {})
    ctrl_params = dict(ctrl.get("params") or {})
    c = Campaign(name=str(data.get("name", default_name)), runs=runs, seed=seed, deviation=bool(data.get("deviation",
                 False)), plant_model=variant, rate_hz=float(rate), plant_params=plant_params, plan_model=plan_model,
                 tf_s=planner.get("tf_s"), min_tension_N=planner.get("min_tension_N"), controller=kind,
                 schedule=schedule, controller_params=ctrl_params, capture_tolerance_m=float(tol),
                 end_time_s=None if end is None else float(end), dispersions=dispersions, source=text)
    check_buildable(c)
    return c


def check_buildable(c: Campaign) -> None:
    """Every parameter name known and the nominal run's plant and controller valid (before anything runs)."""
    from . import core_loop

    known = core_loop.known_plant_parameters()
    unknown = sorted(set(c.plant_params) - known)
    if unknown:
        raise CampaignError(f"unknown plant parameter(s) {unknown} in plant.params")
    for d in c.dispersions:
        q = QUANTITIES[d.name]
        if q.param is not None and q.param not in known:
            raise CampaignError(f"dispersion {d.name} sets plant parameter {q.param!r}, which this build's plant "
                                f"does not have (needs the truth plant)")
    cfg = loop_config(c, {d.name: nominal_value(d) for d in c.dispersions}, 0)
    try:
        core_loop.build_plant(cfg.plant, 1.0)
        core_loop.build_tracker(cfg.controller, None)
    except (ValueError, TypeError, KeyError) as exc:
        raise CampaignError(f"invalid plant or controller settings: {exc}") from None


def nominal_value(d: Dispersion):
    if d.dist == "normal":
        return d.a
    if d.dist == "uniform":
        return (d.a + d.b) / 2
    if d.dist == "fixed":
        return d.a
    return d.a[0]


# ============================================================================ runs
def run_seed(master: int, run_id: int) -> int:
    """The seed of run `run_id` (numpy SeedSequence(master, spawn_key=(run_id,)), 63 bits)."""
    ss = np.random.SeedSequence(master, spawn_key=(run_id,))
    return int(ss.generate_state(1, np.uint64)[0]) >> 1


def sample_run(c: Campaign, run_id: int) -> tuple[int, dict]:
    """(run seed, dispersed values by name) of one run; each dispersion has its own stream."""
    seed = run_seed(c.seed, run_id)
    values = {}
    for d in c.dispersions:
        rng = np.random.default_rng([seed, zlib.crc32(d.name.encode())])
        values[d.name] = d.sample(rng, QUANTITIES[d.name])
    return seed, values


def run_spec(c: Campaign, values: dict, seed: int):
    """The RunSpec of a run: nominal settings, campaign overrides, then the dispersed values; the seeds of the
    sensor noise and the command drops from the run seed. CampaignError if the spec refuses the values."""
    from .spec import RunSpec, SpecError
    from tsr_plant import plant_params

    plant = dict(c.plant_params)
    plant["sensor_seed"] = int(seed % (2**31 - 1))
    plant["actuator_seed"] = int((seed >> 31) % (2**31 - 1))
    arrays: dict[str, list] = {}
    defaults = plant_params.defaults()
    for name, v in values.items():
        q = QUANTITIES[name]
        if q.param is None:
            continue
        if q.index is None:
            plant[q.param] = v
        else:
            arr = arrays.setdefault(q.param, list(plant.get(q.param, defaults[q.param])))
            arr[q.index] = float(v)
    plant.update(arrays)
    if "fault_duration_s" in values:
        plant["fault_end_s"] = float(plant.get("fault_start_s", 0.0)) + float(values["fault_duration_s"])
    thr, mode = plant.get("fault_thruster", "none"), plant.get("fault_mode", "none")
    if thr == "none" or mode == "none":  # one of them off: no fault
        plant["fault_thruster"], plant["fault_mode"] = "none", "none"
    fields = RunSpec.fields_of_plant_values(plant)
    if c.end_time_s is not None:
        fields["end_time_s"] = c.end_time_s
    try:
        return RunSpec(deviation=c.deviation, plant_model=c.plant_model, rate_hz=c.rate_hz, plan_model=c.plan_model,
                       tf_s=c.tf_s, min_tension_N=c.min_tension_N, controller=c.controller, schedule=c.schedule,
                       controller_params=dict(c.controller_params), **fields)
    except SpecError as exc:
        raise CampaignError(f"invalid plant or controller settings: {exc}") from None


def loop_config(c: Campaign, values: dict, seed: int):
    """The core-loop configuration of a run (its RunSpec's)."""
    return run_spec(c, values, seed).loop_config()


def plan_spec(c: Campaign):
    """What the planner is told: the nominal run's RunSpec's plan (no dispersion reaches the planner)."""
    from .spec import RunSpec
    return RunSpec(plan_model=c.plan_model, tf_s=c.tf_s, min_tension_N=c.min_tension_N).plan_spec()


METRIC_COLUMNS = ("final_error_C_m", "final_error_B_m", "final_error_C_plan_m", "fuel_F_Bx", "fuel_F_Bz", "fuel_F_M",
                  "fuel_total", "J", "sat_l_ddot0", "sat_F_Bx", "sat_F_Bz", "sat_F_M", "max_error_l",
                  "max_error_theta", "max_error_phi", "max_position_error_C_m", "min_tension_N", "slack_percent",
                  "sim_time_s")
INT_COLUMNS = ("run_id", "seed", "steps", "dropped_commands")
STR_COLUMNS = ("status", "reason")
NONIDENTITY_COLUMNS = ("wall_s", "cpu_s", "worker")  # excluded from reproducibility comparisons


def run_one(payload: dict, run_id: int, trajectory) -> dict:
    """One run as a results row. Never raises: an exception is a row with status 'failed' and the reason."""
    from . import core_loop

    w0, c0 = time.perf_counter(), time.process_time()
    c = Campaign.from_payload(payload) if isinstance(payload, dict) else payload
    row = {k: math.nan for k in METRIC_COLUMNS}
    row.update(run_id=int(run_id), seed=0, steps=0, dropped_commands=0, status="failed", reason="")
    try:
        seed, values = sample_run(c, run_id)
        row["seed"] = seed
        for name, v in values.items():
            row[f"d_{name}"] = v
        cfg = loop_config(c, values, seed)
        res = core_loop.fly(cfg, trajectory, record_y=False)
        d = float(cfg.plant.get("d", core_loop.plant_defaults()["d"]))
        s = core_loop.summarize(res, trajectory, d)
        row["status"], row["reason"], row["steps"] = s["status"], s["reason"], int(s["steps"])
        if s["steps"] > 0:
            f, sat = s["fuel"], s["saturation_percent"]
            row.update(final_error_C_m=s["final_error_C_m"], final_error_B_m=s["final_error_B_m"],
                       fuel_F_Bx=f["F_Bx"], fuel_F_Bz=f["F_Bz"], fuel_F_M=f["F_M"], fuel_total=f["total"], J=f["J"],
                       sat_l_ddot0=sat["l_ddot0"], sat_F_Bx=sat["F_Bx"], sat_F_Bz=sat["F_Bz"], sat_F_M=sat["F_M"],
                       max_error_l=s["max_error_l"], max_error_theta=s["max_error_theta"],
                       max_error_phi=s["max_error_phi"], max_position_error_C_m=s["max_position_error_C_m"],
                       min_tension_N=_float(s["min_tether_tension_N"]), slack_percent=_float(s["slack_percent"]),
                       dropped_commands=int(s["dropped_commands"]), sim_time_s=float(res.t[s["steps"]]))
            x_end = res.x[s["steps"]]
            row["final_error_C_plan_m"] = _plan_error(trajectory, float(res.t[s["steps"]]), x_end)
            if s["status"] == "ok" and not all(math.isfinite(row[k]) for k in ("final_error_C_m", "fuel_total")):
                row["status"], row["reason"] = "diverged", "non-finite final error or fuel"
    except Exception as exc:  # noqa: BLE001  (a run that raises is a row, never a crashed campaign)
        row["status"], row["reason"] = "failed", f"{type(exc).__name__}: {exc}"[:500]
    row["wall_s"] = time.perf_counter() - w0
    row["cpu_s"] = time.process_time() - c0
    row["worker"] = f"{os.uname().nodename}:{os.getpid()}"
    return row


def _float(v) -> float:
    """A summary value as a results float (None: not available -> nan)."""
    return math.nan if v is None else float(v)


def _plan_error(trajectory, t: float, x) -> float:
    xr, _ = trajectory.sample(t - trajectory.start_time)
    c = np.array([x[0] * math.cos(x[2]), -x[0] * math.sin(x[2])])
    cr = np.array([xr[0] * math.cos(xr[2]), -xr[0] * math.sin(xr[2])])
    return float(np.linalg.norm(c - cr))


def run_chunk(payload: dict, run_ids: list, trajectory) -> list:
    return [run_one(payload, i, trajectory) for i in run_ids]


# ============================================================================ results (Parquet)
def arrow_schema(c: Campaign):
    import pyarrow as pa

    fields = [pa.field("run_id", pa.int64()), pa.field("seed", pa.int64()), pa.field("status", pa.string()),
              pa.field("reason", pa.string())]
    for d in c.dispersions:
        q = QUANTITIES[d.name]
        typ = pa.string() if q.choices is not None else (pa.int64() if q.integer else pa.float64())
        fields.append(pa.field(f"d_{d.name}", typ))
    fields += [pa.field(k, pa.float64()) for k in METRIC_COLUMNS]
    fields += [pa.field("steps", pa.int64()), pa.field("dropped_commands", pa.int64()),
               pa.field("wall_s", pa.float64()), pa.field("cpu_s", pa.float64()), pa.field("worker", pa.string())]
    meta = {"tsr_campaign": json.dumps({"schema": SCHEMA_VERSION, "name": c.name, "seed": c.seed,
                                        "capture_tolerance_m": c.capture_tolerance_m, "end_time_s": c.end_time_s,
                                        "dispersions": {d.name: d.describe() for d in c.dispersions},
                                        "plant_model": c.plant_model, "controller": c.controller})}
    return pa.schema(fields, metadata=meta)


class ResultStore:
    """DIR/results.parquet/: one Parquet part per flush, each written to a temporary name and renamed, so a
    killed campaign leaves only complete parts."""

    def __init__(self, out: Path, schema):
        self.dir = Path(out) / RESULTS_DIR
        self.schema = schema
        self._seq = 0
        self._journal_fh = None

    @property
    def journal(self) -> Path:
        """Rows finished since the last part, one JSON line each (a line cut by a kill is ignored)."""
        return self.dir.parent / "journal.jsonl"

    def parts(self) -> list[Path]:
        return sorted(self.dir.glob("part-*.parquet")) if self.dir.is_dir() else []

    def journal_rows(self) -> list[dict]:
        rows = []
        try:
            text = self.journal.read_text()
        except OSError:
            return rows
        for line in text.splitlines():
            try:
                rows.append(json.loads(line))
            except ValueError:
                pass  # the last line of a killed writer
        return rows

    def finished_ids(self) -> set[int]:
        import pyarrow.parquet as pq
        ids: set[int] = {int(r["run_id"]) for r in self.journal_rows() if "run_id" in r}
        for p in self.parts():
            ids.update(pq.read_table(p, columns=["run_id"]).column("run_id").to_pylist())
        return ids

    def record(self, row: dict) -> None:
        """Persist one finished row at once (journal line, flushed to the OS)."""
        self.dir.parent.mkdir(parents=True, exist_ok=True)
        if self._journal_fh is None:
            self._journal_fh = open(self.journal, "a")
        self._journal_fh.write(json.dumps({f.name: row.get(f.name) for f in self.schema}) + "\n")
        self._journal_fh.flush()

    def flush(self) -> None:
        """Move the journal's rows into a Parquet part (then empty the journal)."""
        rows = self.journal_rows()
        if rows:
            self.append(rows)
        if self._journal_fh is not None:
            self._journal_fh.close()
            self._journal_fh = None
        if self.journal.exists():
            self.journal.unlink()

    def append(self, rows: list[dict]) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        if not rows:
            return
        self.dir.mkdir(parents=True, exist_ok=True)
        table = pa.Table.from_pylist([{f.name: r.get(f.name) for f in self.schema} for r in rows], schema=self.schema)
        while True:
            path = self.dir / f"part-{time.time_ns():020d}-{os.getpid()}-{self._seq:05d}.parquet"
            self._seq += 1
            if not path.exists():
                break
        tmp = self.dir / ("." + path.name + ".tmp")
        pq.write_table(table, tmp)
        os.replace(tmp, path)

    def compact(self) -> None:
        """Merge the parts into one, sorted by run id (duplicates from a kill during a previous compaction dropped)."""
        import pyarrow.parquet as pq

        parts = self.parts()
        if len(parts) <= 1:
            return
        table = read_results(self.dir)
        out = self.dir / f"part-{time.time_ns():020d}-{os.getpid()}-all.parquet"
        tmp = self.dir / ("." + out.name + ".tmp")
        pq.write_table(table.cast(self.schema) if table.schema.names == self.schema.names else table, tmp)
        os.replace(tmp, out)
        for p in parts:
            p.unlink()


def read_results(path):
    """All rows of a results directory (or one Parquet file), sorted by run id, first row per run id kept."""
    import pyarrow as pa
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    path = Path(path)
    if path.is_dir():
        parts = sorted(path.glob("part-*.parquet"))
        if not parts:
            raise CampaignError(f"{path}: no results (no part-*.parquet files)")
        tables = [pq.read_table(p) for p in parts]
        table = pa.concat_tables(tables, promote_options="default")
        table = table.replace_schema_metadata(tables[0].schema.metadata)
    elif path.is_file():
        try:
            table = pq.read_table(path)
        except (OSError, pa.ArrowInvalid) as exc:
            raise CampaignError(f"{path}: not a readable Parquet file ({exc})") from None
    else:
        raise CampaignError(f"{path}: no such results file or directory")
    order = pc.sort_indices(table, sort_keys=[("run_id", "ascending")])
    table = table.take(order)
    ids = table.column("run_id").to_pylist()
    keep = [i for i, r in enumerate(ids) if i == 0 or ids[i - 1] != r]
    return table.take(pa.array(keep, type=pa.int64())) if len(keep) != len(ids) else table


# ============================================================================ orchestration (Dask)
class Progress:
    def __init__(self, total: int, done0: int, quiet: bool):
        self.total, self.done0, self.quiet = total, done0, quiet
        self.done, self.failed = done0, 0
        self.t0 = time.monotonic()
        self._last = 0.0
        self._tty = sys.stderr.isatty()

    def update(self, row: dict, force: bool = False) -> None:
        if row is not None:
            self.done += 1
            self.failed += row["status"] != "ok"
        now = time.monotonic()
        if self.quiet or (not force and now - self._last < (0.25 if self._tty else 2.0)):
            return
        self._last = now
        el = now - self.t0
        rate = (self.done - self.done0) / el if el > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else math.inf
        width = 30
        filled = int(width * self.done / max(1, self.total))
        bar = "#" * filled + "." * (width - filled)
        eta_s = f"{eta:5.0f} s" if math.isfinite(eta) else "    ? s"
        line = (f"[tsr-campaign] [{bar}] {self.done}/{self.total} runs ({self.failed} not ok), {rate:5.1f} runs/s, "
                f"ETA {eta_s}")
        print(("\r" + line) if self._tty else line, end="" if self._tty else "\n", file=sys.stderr, flush=True)

    def close(self) -> None:
        self.update(None, force=True)
        if self._tty and not self.quiet:
            print(file=sys.stderr)


def connect(scheduler: str | None, workers: int):
    """(client, cluster or None). Raises CampaignError for an unreachable scheduler."""
    import logging

    from dask.distributed import Client, LocalCluster

    if scheduler:
        if not scheduler.startswith(("tcp://", "tls://", "inproc://", "ws://", "wss://")):
            raise CampaignError(f"--scheduler {scheduler!r}: expected an address like tcp://HOST:PORT")
        try:
            return Client(scheduler, timeout="5s", set_as_default=False), None
        except (OSError, TimeoutError, ValueError) as exc:
            raise CampaignError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address=None, silence_logs=logging.ERROR)
    client = Client(cluster, set_as_default=False)
    try:
        from distributed.diagnostics.plugin import WorkerPlugin

        class QuietWorkers(_QuietWorkers, WorkerPlugin):
            pass

        client.register_plugin(QuietWorkers())
    except Exception:  # noqa: BLE001  (cosmetic: tracebacks of the workers on Ctrl-C)
        pass
    return client, cluster


class _QuietWorkers:
    """Worker plugin of the embedded cluster: a terminal Ctrl-C (SIGINT to the whole process group) is handled by
    the client, which keeps the finished runs and closes the cluster; the worker processes ignore it."""

    name = "tsr-campaign-ignore-sigint"

    def setup(self, worker):
        import threading
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, signal.SIG_IGN)

    def teardown(self, worker):
        pass


def _check_out(c, store, meta_path, resume: bool) -> None:
    out = meta_path.parent
    if store.parts() or meta_path.exists():
        if not resume:
            raise CampaignError(f"{out} already holds a campaign: use --resume to continue it or another --out")
        try:
            previous = json.loads(meta_path.read_text())
        except (OSError, ValueError):
            raise CampaignError(f"{out}: campaign.json missing or unreadable; cannot resume safely") from None
        if previous.get("identity") != c.identity():
            raise CampaignError(f"{out} holds a different campaign (file, seed or dispersions changed): "
                                "use another --out")


def execute(c: Campaign, out: Path, *, workers: int, scheduler: str | None, resume: bool, quiet: bool,
            flush_every_s: float = 10.0, chunk: int = 1) -> dict:
    """Run the campaign; returns a summary dict. Raises CampaignError for bad input before writing anything."""
    from . import core_loop

    t_start = time.monotonic()
    out = Path(out)
    schema = arrow_schema(c)
    store = ResultStore(out, schema)
    meta_path = out / "campaign.json"
    external = connect(scheduler, workers) if scheduler else None  # an unreachable scheduler: before anything
    try:
        _check_out(c, store, meta_path, resume)
    except CampaignError:
        if external is not None:
            external[0].close()
        raise
    done_ids = store.finished_ids() if resume else set()
    todo = [i for i in range(c.runs) if i not in done_ids]
    if external is not None:
        client, cluster = external
    else:
        client, cluster = (None, None) if workers == 0 else connect(None, workers)
    loop_wall = 0.0
    interrupted = False
    prev_handler = signal.getsignal(signal.SIGTERM)
    try:
        traj = core_loop.plan(plan_spec(c))
        out.mkdir(parents=True, exist_ok=True)
        (out / "plans").mkdir(exist_ok=True)
        plan_path = out / "plans" / f"plan-{plan_spec(c).key()}.npz"
        if not plan_path.exists():
            traj.save(plan_path)  # the plan the runs flew, for replay
        meta = {"identity": c.identity(), "runs": c.runs, "plan": plan_path.name, "name": c.name}
        meta_path.write_text(json.dumps(meta, indent=1))
        (out / "campaign.yaml").write_text(c.source)

        def on_term(signum, frame):
            raise KeyboardInterrupt

        signal.signal(signal.SIGTERM, on_term)
        progress = Progress(c.runs, len(done_ids), quiet)
        store.flush()  # rows a killed run left in the journal become a part first
        payload = c.to_payload()
        counts = {"ok": 0, "failed": 0, "diverged": 0}
        t_loop = time.monotonic()
        flushed = [time.monotonic()]  # when Parquet was last written

        def take(rows) -> None:
            """Record finished rows at once (journal), count them, show progress, write Parquet every so often."""
            for row in rows:
                store.record(row)
                counts[row["status"]] = counts.get(row["status"], 0) + 1
                progress.update(row)
            if time.monotonic() - flushed[0] > flush_every_s:
                store.flush()
                flushed[0] = time.monotonic()

        try:
            if client is None:
                for i in todo:
                    take([run_one(payload, i, traj)])
            else:
                from dask.distributed import as_completed

                traj_f = client.scatter(traj, broadcast=True, hash=False)
                payload_f = client.scatter(payload, broadcast=True, hash=False)
                chunks = [todo[k:k + chunk] for k in range(0, len(todo), chunk)]
                futures = [client.submit(run_chunk, payload_f, ids, traj_f, pure=False, retries=0) for ids in chunks]
                try:
                    for fut in as_completed(futures, loop=client.loop):
                        try:
                            rows = fut.result()
                        except Exception as exc:  # noqa: BLE001  (a lost worker: the chunk's runs become rows)
                            rows = [dict({k: math.nan for k in METRIC_COLUMNS}, run_id=i, seed=run_seed(c.seed, i),
                                         steps=0, dropped_commands=0, status="failed", wall_s=math.nan,
                                         reason=f"task error: {type(exc).__name__}: {exc}"[:500], worker="")
                                    for i in chunks[futures.index(fut)]]
                        take(rows)
                finally:
                    left = [f for f in futures if not f.done()]
                    if left:
                        try:
                            client.cancel(left)  # one call (a cancel per future is a round trip each)
                        except Exception:  # noqa: BLE001  (closing anyway)
                            pass
        except KeyboardInterrupt:
            interrupted = True
        finally:
            store.flush()
            progress.close()
        loop_wall = time.monotonic() - t_loop
        if not interrupted:
            store.compact()
    finally:
        signal.signal(signal.SIGTERM, prev_handler)
        if cluster is not None:
            import logging
            # closing with cancelled tasks in flight makes the scheduler log closed-comm errors: not ours to show
            for name in ("distributed", "distributed.scheduler", "distributed.core", "distributed.batched",
                         "distributed.client", "distributed.worker", "distributed.nanny"):
                logging.getLogger(name).setLevel(logging.CRITICAL + 1)  # the scheduler logs these at CRITICAL
        if client is not None:
            try:
                client.close(timeout=10)
            except Exception:  # noqa: BLE001
                pass
        if cluster is not None:
            try:
                cluster.close(timeout=10)
            except Exception:  # noqa: BLE001
                pass
    wall = time.monotonic() - t_start
    n_new = sum(counts.values())
    return {"campaign": c.name, "out": str(out), "results": str(store.dir), "runs": c.runs,
            "skipped_finished": len(done_ids), "ran": n_new, "status_counts": counts, "interrupted": interrupted,
            "wall_s": wall, "runs_wall_s": loop_wall, "setup_wall_s": t_loop - t_start,
            "runs_per_s": n_new / loop_wall if loop_wall > 0 else None,
            "workers": "in-process" if client is None else (scheduler or f"LocalCluster({workers})"),
            "plan": str(out / "plans")}


# ============================================================================ replay through the ROS SIL
def _yaml_float(v: float) -> str:
    """repr(v) in a form YAML 1.1 (PyYAML) reads back as the same float: a mantissa with a dot, a signed
    exponent ('1e-05' would be a string there, '1.0e-05' is the float)."""
    text = repr(float(v))
    mant, e, exp = text.partition("e")
    if "." not in mant and mant.lstrip("-").isdigit():
        mant += ".0"
    if e and exp[:1] not in "+-":
        exp = "+" + exp
    return mant + (("e" + exp) if e else "")


def _format_param(v) -> str:
    """A --plant-param value (tsr-sil parses values as YAML)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_yaml_float(x) for x in v) + "]"
    if isinstance(v, float):
        return _yaml_float(v)
    return str(v)


def replay_argv(c: Campaign, run_id: int, plan_path: Path, bag: Path | None, as_json: bool = True) -> list[str]:
    """The tsr-sil command line that re-flies run `run_id` through the ROS lockstep SIL (plant parameters via
    --plant-param NAME=VALUE, one per value that differs from the plant node's default; values in YAML syntax
    that reads back bit-exactly: floats with a dot and a signed exponent, arrays as [a, b, c])."""
    from . import core_loop

    if c.controller_params:
        raise CampaignError("replay: controller.params cannot be passed to tsr-sil (only kind, schedule, rate)")
    seed, values = sample_run(c, run_id)
    cfg = loop_config(c, values, seed)
    argv = ["--scenario", "chapter", "--plan", str(plan_path), "--plant-model", c.plant_model,
            "--controller", c.controller, "--schedule", c.schedule, "--rate", repr(c.rate_hz)]
    if c.deviation:
        argv.append("--deviation")
    if bag is not None:
        argv += ["--bag", str(bag)]
    if as_json:
        argv.append("--json")
    defaults = core_loop.plant_defaults()
    managed = {"model_variant", "control_period_s", "apply_deviation", "deviation_length_m", "deviation_angle_deg"}
    for name in sorted(cfg.plant):
        v = cfg.plant[name]
        if name in managed or defaults.get(name) == v:
            continue
        argv += ["--plant-param", f"{name}={_format_param(v)}"]
    if c.end_time_s is not None:
        argv += ["--plant-param", f"end_time_s={_yaml_float(c.end_time_s)}"]
    return argv


def sil_has_plant_param() -> bool:
    from . import sil
    return any("--plant-param" in a.option_strings for a in sil.build_parser()._actions)


def replay(c: Campaign, out: Path, run_id: int, bag: Path | None, as_json: bool) -> int:
    from . import sil

    if not 0 <= run_id < c.runs:
        raise CampaignError(f"run id {run_id} outside 0..{c.runs - 1}")
    plans = sorted((out / "plans").glob("plan-*.npz")) if (out / "plans").is_dir() else []
    key = plan_spec(c).key()
    plan_path = out / "plans" / f"plan-{key}.npz"
    if not plan_path.exists():
        from . import core_loop
        traj = core_loop.plan(plan_spec(c))
        plan_path.parent.mkdir(parents=True, exist_ok=True)
        traj.save(plan_path)
    del plans
    argv = replay_argv(c, run_id, plan_path, bag, as_json)
    if any(a == "--plant-param" for a in argv) and not sil_has_plant_param():
        raise CampaignError("replay needs tsr-sil --plant-param (not in this build) to pass the dispersed values: "
                            + " ".join(argv))
    print(f"[tsr-campaign] replay run {run_id}: tsr-sil {' '.join(argv)}", file=sys.stderr, flush=True)
    return sil.main(argv)


# ============================================================================ CLI
def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="tsr-campaign", description=__doc__.splitlines()[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    p.add_argument("file", type=Path, help="campaign file (YAML)")
    p.add_argument("--runs", type=int, default=None, help="number of runs (overrides the file)")
    p.add_argument("--workers", type=int, default=None,
                   help="embedded LocalCluster worker processes (default: one per core; 0: in this process)")
    p.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler, tcp://HOST:PORT")
    p.add_argument("--out", type=Path, default=None, help=f"output directory (default {DEFAULT_OUT_ROOT}/NAME)")
    p.add_argument("--resume", action="store_true", help="continue the campaign in --out, skipping finished run ids")
    p.add_argument("--json", action="store_true", help="print one JSON summary on stdout, no progress bar")
    return p


def replay_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="tsr-campaign replay",
                                description="re-fly one run of a campaign through the ROS lockstep SIL (tsr-sil)")
    p.add_argument("run_id", type=int)
    p.add_argument("--out", type=Path, default=None, help="the campaign's output directory (holds campaign.yaml)")
    p.add_argument("--campaign", type=Path, default=None, help="the campaign file (instead of --out)")
    p.add_argument("--bag", type=Path, default=None, help="record the replay to this MCAP file")
    p.add_argument("--json", action="store_true", help="tsr-sil --json summary")
    p.add_argument("--print-argv", action="store_true", help="only print the tsr-sil arguments")
    return p


def _fail(msg: str) -> int:
    print(f"tsr-campaign: {msg}", file=sys.stderr)
    return 2


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "report":
        from . import campaign_report
        return campaign_report.main(argv[1:])
    if argv and argv[0] == "replay":
        return _replay_main(argv[1:])
    args = build_parser().parse_args(argv)
    try:
        if args.runs is not None and args.runs < 1:
            raise CampaignError(f"--runs {args.runs}: N must be >= 1")
        workers = (os.cpu_count() or 1) if args.workers is None else args.workers
        if workers < 0:
            raise CampaignError(f"--workers {workers} must be >= 0")
        c = load_campaign(args.file, args.runs)
        out = args.out or DEFAULT_OUT_ROOT / c.name
        summary = execute(c, out, workers=workers, scheduler=args.scheduler, resume=args.resume, quiet=args.json)
    except CampaignError as exc:
        return _fail(str(exc))
    except RuntimeError as exc:  # planning failed: nothing to fly
        print(f"tsr-campaign: {exc}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(summary))
    else:
        s = summary
        print(f"campaign {s['campaign']}: {s['ran']} runs in {s['wall_s']:.1f} s (set-up {s['setup_wall_s']:.1f} s, runs "
              f"{s['runs_per_s'] or 0:.1f}/s on {s['workers']}), {s['skipped_finished']} already finished; "
              f"status {s['status_counts']}; "
              f"results in {s['results']}" + (" (interrupted)" if s["interrupted"] else ""))
    return 130 if summary["interrupted"] else 0


def _replay_main(argv) -> int:
    args = replay_parser().parse_args(argv)
    try:
        if args.campaign is not None:
            c = load_campaign(args.campaign)
            out = args.out or DEFAULT_OUT_ROOT / c.name
        else:
            out = args.out
            if out is None:
                raise CampaignError("replay needs --out DIR (a campaign's output directory) or --campaign FILE.yaml")
            if not (out / "campaign.yaml").exists():
                raise CampaignError(f"{out}: no campaign.yaml (not a campaign output directory)")
            meta = json.loads((out / "campaign.json").read_text())
            c = load_campaign(out / "campaign.yaml", meta.get("runs"))
        if args.print_argv:
            key = plan_spec(c).key()
            print(json.dumps(replay_argv(c, args.run_id, out / "plans" / f"plan-{key}.npz", args.bag, args.json)))
            return 0
        return replay(c, out, args.run_id, args.bag, args.json)
    except CampaignError as exc:
        return _fail(str(exc))


if __name__ == "__main__":
    sys.exit(main())
