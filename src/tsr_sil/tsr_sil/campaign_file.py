"""The campaign file (YAML, schema in docs/campaign.md): `Campaign`, what a file says, parsed and checked.

Buildability of the nominal run (parameter names known to the plant, values the nodes accept) is checked by
`campaign_runs.load_campaign`, which builds runs; this module knows the file only.
"""
from __future__ import annotations

import dataclasses
import json
import math
import re
from pathlib import Path

from .campaign_dispersions import CampaignError, Dispersion, _show, parse_correlations, parse_dispersion, parse_sweep

CONTROLLER_KINDS = ("coordinated", "traditional", "open-loop", "attitude-only")
SCHEDULES = ("scheduled", "constant")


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
    plan_file: str | None = None  # a pinned plan (Trajectory.save .npz, absolute path); None: planned here
    plan_sha256: str | None = None  # SHA-256 of the pinned plan file's bytes (part of the identity)
    correlations: tuple = ()  # ((names, Cholesky factor), ...) of correlated normal dispersions
    sweep: tuple = ()  # ((quantity, values), ...): one or two swept quantities
    runs_per_point: int = 0  # a sweep's Monte Carlo runs per point (runs = points x runs_per_point)
    approach: str = "chapter"  # the per-state controller (tsr_sil.approaches); not chapter: its own guidance

    @property
    def sweep_names(self) -> tuple:
        return tuple(name for name, _ in self.sweep)

    @property
    def dispersed(self) -> list[str]:
        return [d.name for d in self.dispersions]

    def identity(self) -> dict:
        """What must match for --resume (everything but runs)."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
             if f.name not in ("runs", "source", "plan_file")}  # the plan by its content, not its path
        if not self.sweep:  # a campaign file of before sweeps resumes as it did
            for k in ("correlations", "sweep", "runs_per_point"):
                if not d[k]:
                    d.pop(k)
        if d.get("approach") == "chapter":  # and one of before approaches
            d.pop("approach")
        d["dispersions"] = [dataclasses.asdict(x) for x in self.dispersions]
        return json.loads(json.dumps(d, default=list))

    def to_payload(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_payload(cls, p: dict) -> "Campaign":
        names = {f.name for f in dataclasses.fields(cls)}
        p = {k: v for k, v in p.items() if k in names}  # the payload also carries code version and plan hash
        p["dispersions"] = tuple(Dispersion(**d) if isinstance(d, dict) else d for d in p["dispersions"])
        p["sweep"] = tuple((n, tuple(v)) for n, v in p.get("sweep", ()))
        p["correlations"] = tuple((tuple(n), tuple(tuple(r) for r in m)) for n, m in p.get("correlations", ()))
        return cls(**p)


_TOP_KEYS = {"name", "scenario", "deviation", "runs", "seed", "plant", "planner", "controller", "dispersions",
             "capture_tolerance_m", "end_time_s", "schema", "plan", "plan_sha256", "correlations", "sweep",
             "approach"}


def _section(data: dict, key: str, allowed: set) -> dict:
    sec = data.get(key)
    if sec is None:
        return {}
    if not isinstance(sec, dict):
        raise CampaignError(f"'{key}' must be a mapping")
    if any(not isinstance(k, str) for k in sec):
        raise CampaignError(f"'{key}': keys must be strings")
    extra = sorted(set(sec) - allowed)
    if extra:
        raise CampaignError(f"unknown key(s) {extra} in '{key}' (allowed: {sorted(allowed)})")
    return sec


def plant_variants() -> tuple:
    from tsr_plant import model, plant_core
    return tuple(getattr(plant_core, "PLANT_VARIANTS", model.VARIANTS))


MAX_RUNS = 10_000_000  # run ids are generated lazily; the bound keeps a typo from meaning "forever"
MAX_FILE_BYTES = 1_000_000
NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}")  # a plain file name (no '/', no '..')


def _strict_loader():
    """A PyYAML SafeLoader that refuses aliases (no billion laughs) and duplicate keys, and reads YAML 1.2
    number forms too (5.0e4, 1e-3: strings in YAML 1.1) as floats."""
    import yaml

    class StrictLoader(yaml.SafeLoader):
        def compose_node(self, parent, index):
            if self.check_event(yaml.AliasEvent):
                event = self.peek_event()
                raise CampaignError(f"YAML aliases (*{event.anchor}) are not allowed in a campaign file "
                                    f"(line {event.start_mark.line + 1})")
            return super().compose_node(parent, index)

        def construct_mapping(self, node, deep=False):
            seen = set()
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=deep)
                try:
                    dup = key in seen
                except TypeError:
                    raise CampaignError(f"a mapping key must be a plain value (line {key_node.start_mark.line + 1})"
                                        ) from None
                if dup:
                    raise CampaignError(f"duplicate key {_show(key)} (line {key_node.start_mark.line + 1})")
                seen.add(key)
            return super().construct_mapping(node, deep=deep)

    StrictLoader.add_implicit_resolver(
        "tag:yaml.org,2002:float",
        re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"), list("-+0123456789."))
    return StrictLoader


def _check_finite(node, where: str = "") -> None:
    """Every number in the file finite (.inf and .nan refused wherever they are)."""
    if isinstance(node, float) and not math.isfinite(node):
        raise CampaignError(f"{where or 'a value'}={node!r}: numbers must be finite")
    if isinstance(node, dict):
        for k, v in node.items():
            _check_finite(v, f"{where}.{k}" if where else str(k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            _check_finite(v, f"{where}[{i}]")


def load_campaign(path, runs_override: int | None = None, pinned_plan: Path | None = None) -> Campaign:
    """`pinned_plan`: where the file's `plan:` is now (a campaign's copy in DIR/plans/, for replay)."""
    path = Path(path)
    try:
        if path.is_file() and path.stat().st_size > MAX_FILE_BYTES:
            raise CampaignError(f"campaign file {path}: larger than {MAX_FILE_BYTES // 1000} kB")
        raw = path.read_bytes()
    except OSError as exc:
        raise CampaignError(f"cannot read campaign file {path}: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise CampaignError(f"campaign file {path} is not a text (UTF-8) file") from None
    data = yaml_load(text, f"campaign file {path}")
    if pinned_plan is not None and isinstance(data, dict) and data.get("plan") is not None:
        data = dict(data, plan=str(Path(pinned_plan).resolve()))
    return parse_campaign(data, text, default_name=path.stem, runs_override=runs_override, base_dir=path.parent)


def file_sha256(path: Path) -> str:
    import hashlib
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _pinned_plan(data: dict, base_dir: Path | None) -> tuple[str | None, str | None]:
    """(absolute path, SHA-256) of `plan: FILE` (relative to the campaign file); `plan_sha256:` if given must
    match the file's bytes."""
    plan = data.get("plan")
    want = data.get("plan_sha256")
    if plan is None:
        if want is not None:
            raise CampaignError("plan_sha256 without plan: FILE")
        return None, None
    if not isinstance(plan, str) or not plan:
        raise CampaignError(f"plan={_show(plan)} must be the path of a plan file (.npz, tsr-plan --out)")
    path = Path(plan) if Path(plan).is_absolute() or base_dir is None else Path(base_dir) / plan
    try:
        digest = file_sha256(path)
    except OSError as exc:
        raise CampaignError(f"plan {path}: cannot read it ({exc.strerror or exc})") from None
    if want is not None and (not isinstance(want, str) or want.lower() != digest):
        raise CampaignError(f"plan {path}: SHA-256 {digest[:16]}... differs from plan_sha256={_show(want)}")
    return str(path.resolve()), digest


def yaml_load(text: str, what: str = "campaign file"):
    """YAML text with the strict loader (aliases and duplicate keys refused; YAML 1.1 and 1.2 numbers)."""
    import yaml

    try:
        return yaml.load(text, Loader=_strict_loader())  # noqa: S506  (a SafeLoader, stricter)
    except yaml.YAMLError as exc:
        raise CampaignError(f"{what} is not valid YAML: {str(exc).splitlines()[0]}") from None
    except RecursionError:
        raise CampaignError(f"{what}: nested too deeply") from None


def _number(where: str, v, lo: float | None = None, lo_open: bool = False, hi: float | None = None,
            integer: bool = False):
    """A finite number (an int when `integer`), in range; bools and strings (a quoted '5') refused."""
    kinds = (int,) if integer else (int, float)
    if isinstance(v, bool) or not isinstance(v, kinds) or (isinstance(v, float) and not math.isfinite(v)):
        raise CampaignError(f"{where}={_show(v)} must be {'an integer' if integer else 'a finite number'}")
    if lo is not None and (v < lo or (lo_open and v == lo)):
        raise CampaignError(f"{where}={_show(v)} must be {'>' if lo_open else '>='} {lo:g}")
    if hi is not None and v > hi:
        raise CampaignError(f"{where}={_show(v)} must be <= {hi:g}")
    return v


def _choice(where: str, v, allowed) -> str:
    if not isinstance(v, str) or v not in allowed:
        raise CampaignError(f"{where}={_show(v)} not in {list(allowed)}")
    return v


def _params(where: str, sec: dict) -> dict:
    """plant.params / controller.params: a mapping of parameter name to a number, a string, a bool or a list."""
    v = sec.get("params")
    if v is None:
        return {}
    if not isinstance(v, dict):
        raise CampaignError(f"{where}.params must be a mapping of parameter name to value, not {type(v).__name__}")
    for k, x in v.items():
        if not isinstance(k, str):
            raise CampaignError(f"{where}.params: parameter name {_show(k)} must be a string")
        if isinstance(x, (dict, type(None))):
            raise CampaignError(f"{where}.params.{k}={_show(x)}: a number, string, bool or list")
    return dict(v)


def parse_campaign(data, text: str = "", default_name: str = "campaign", runs_override: int | None = None,
                   base_dir: Path | None = None) -> Campaign:
    from tsr_plant import model

    if not isinstance(data, dict):
        raise CampaignError("campaign file must be a YAML mapping")
    bad_keys = [k for k in data if not isinstance(k, str)]
    if bad_keys:
        raise CampaignError(f"key {_show(bad_keys[0])} must be a string")
    extra = sorted(set(data) - _TOP_KEYS)
    if extra:
        raise CampaignError(f"unknown key(s) {extra} in the campaign file (allowed: {sorted(_TOP_KEYS)})")
    _check_finite(data)
    if data.get("scenario", "chapter") != "chapter":
        raise CampaignError(f"scenario={_show(data.get('scenario'))}: only 'chapter' is available")
    name = data.get("name", default_name)
    if not isinstance(name, str) or not NAME_PATTERN.fullmatch(name) or ".." in name:
        raise CampaignError(f"name={_show(name)} must be a plain file name (letters, digits, '.', '_', '-'; "
                            "no '/' or '..')")
    runs = data.get("runs", 100) if runs_override is None else runs_override
    if isinstance(runs, bool) or not isinstance(runs, int) or not 1 <= runs <= MAX_RUNS:
        raise CampaignError(f"runs={_show(runs)} must be an integer N >= 1 (at most {MAX_RUNS})")
    seed = _number("seed", data.get("seed", 0), lo=0, hi=2**63 - 1, integer=True)
    deviation = data.get("deviation", False)
    if not isinstance(deviation, bool):
        raise CampaignError(f"deviation={_show(deviation)} must be true or false (unquoted)")
    plant = _section(data, "plant", {"model", "rate_hz", "params"})
    planner = _section(data, "planner", {"model", "tf_s", "min_tension_N"})
    ctrl = _section(data, "controller", {"kind", "schedule", "params"})
    variant = plant.get("model", "coupled")
    if not isinstance(variant, str) or variant not in plant_variants():
        raise CampaignError(f"plant model {_show(variant)} is not available in this build "
                            f"(known: {list(plant_variants())})")
    plan_model = _choice("planner.model", planner.get("model", "coupled"), model.VARIANTS)
    rate = _number("plant.rate_hz", plant.get("rate_hz", 10.0), lo=0, lo_open=True, hi=1000)
    kind = _choice("controller.kind", ctrl.get("kind", "coordinated"), CONTROLLER_KINDS)
    schedule = _choice("controller.schedule", ctrl.get("schedule", "scheduled"), SCHEDULES)
    tol = _number("capture_tolerance_m", data.get("capture_tolerance_m", 0.5), lo=0, lo_open=True)
    end = data.get("end_time_s")
    if end is not None:
        end = _number("end_time_s", end, lo=0, lo_open=True, hi=1e7)
    tf = planner.get("tf_s")
    if tf is not None:
        tf = _number("planner.tf_s", tf, lo=0, lo_open=True, hi=1e7)
    tmin = planner.get("min_tension_N")
    if tmin is not None:
        tmin = _number("planner.min_tension_N", tmin, lo=0)
    disp = data.get("dispersions") or {}
    if not isinstance(disp, dict):
        raise CampaignError("'dispersions' must be a mapping of quantity name to distribution")
    for k in disp:
        if not isinstance(k, str):
            raise CampaignError(f"dispersion name {_show(k)} must be a string")
    dispersions = tuple(parse_dispersion(k, v) for k, v in disp.items())
    correlations = parse_correlations(data.get("correlations"), dispersions)
    sweep = parse_sweep(data.get("sweep"), dispersions)
    points = 1
    for _, vals in sweep:
        points *= len(vals)
    if runs * points > MAX_RUNS:
        raise CampaignError(f"sweep: {points} points x {runs} runs is more than {MAX_RUNS} runs")
    from .approaches import APPROACHES
    approach = _choice("approach", data.get("approach", "chapter"), sorted(APPROACHES))
    plan_file, plan_sha = _pinned_plan(data, base_dir)
    c = Campaign(name=name, runs=runs * points, seed=seed, deviation=deviation, plant_model=variant, rate_hz=float(rate),
                 plant_params=_params("plant", plant), plan_model=plan_model, tf_s=tf, min_tension_N=tmin,
                 controller=kind, schedule=schedule, controller_params=_params("controller", ctrl),
                 capture_tolerance_m=float(tol), end_time_s=None if end is None else float(end),
                 dispersions=dispersions, source=text, plan_file=plan_file, plan_sha256=plan_sha,
                 correlations=correlations, sweep=sweep, runs_per_point=runs if sweep else 0, approach=approach)
    return c
