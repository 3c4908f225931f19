"""The campaign file (YAML, schema in docs/campaign.md): `Campaign`, what a file says, parsed and checked.

Buildability of the nominal run (parameter names known to the plant, values the nodes accept) is checked by
`campaign_runs.load_campaign`, which builds runs; this module knows the file only.
"""
from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

from .campaign_dispersions import CampaignError, Dispersion, parse_dispersion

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

    return c


