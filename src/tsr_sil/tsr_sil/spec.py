"""`RunSpec`: the one description of a run (what is flown; how it is run — processes, bag, timeouts — is the
runner's `RunnerOptions`). `tsr-sil` builds it from its arguments (`sil.spec_from_args`), a campaign row from
its draw (`campaign.loop_config`), `replay` from the row; `tsr_sil.run(spec)` flies it through the ROS graph,
`tsr_sil.fly(spec)` through the core loop. Validated on construction (`SpecError` names the field and the
reason); node parameters are checked by the nodes' own tables (tsr_plant.plant_params,
tsr_controller.controller_params, tsr_planner.planner_params), so a value a node refuses, the spec refuses.
`to_dict()` / `from_dict()` round-trip through JSON.
"""
from __future__ import annotations

import dataclasses
import json
import math
from typing import Any, Mapping

from tsr_plant import scenario as _scenario

from .approaches import APPROACHES
from .configs import LoopConfig, PlanSpec

CONTROLLER_KINDS = ("coordinated", "traditional", "open-loop", "attitude-only")
SCHEDULES = ("scheduled", "constant")
COSTS = ("energy", "fuel")
SCENARIOS = ("chapter",)
NODES = ("plant", "controller", "planner")
# what --controller open-loop / attitude-only zero (the feedback they do not close)
_POSITION_GAINS = ("k_pl", "k_dl", "k_pth_scheduled", "k_dth_scheduled", "k_pth_constant", "k_dth_constant")
_ATTITUDE_GAINS = ("k_pph", "k_dph")
# plant parameters the spec sets from its own fields (not through plant_params)
_PLANT_MANAGED = ("model_variant", "control_period_s", "apply_deviation", "deviation_length_m", "deviation_angle_deg",
                  "n_beads", "sensor_seed", "actuator_seed", "end_time_s")
_SENSOR_NAMES = ("sensor_noise_std", "sensor_bias", "sensor_latency_periods", "nav_noise_std", "nav_bias",
                 "nav_latency_periods", "deployer_noise_std", "deployer_bias", "deployer_latency_periods")


class FrozenParams(dict):
    """A read-only name -> value mapping (picklable, hashable by content) for the spec's parameter fields."""

    def _refuse(self, *_args, **_kwargs):
        raise TypeError("a RunSpec's parameters are read-only: use spec.replace(...)")

    __setitem__ = __delitem__ = clear = pop = popitem = setdefault = update = _refuse  # type: ignore[assignment]

    def __reduce__(self):
        return FrozenParams, (dict(self),)

    def __hash__(self):
        return hash(json.dumps(self, sort_keys=True, default=list))


class SpecError(ValueError):
    """A run description that cannot be flown; `field` names what is wrong, the message says why."""

    def __init__(self, field: str, reason: str):
        super().__init__(f"{field}: {reason}")
        self.field, self.reason = field, reason


def _tables() -> dict:
    from tsr_controller.controller_params import PARAMS as CONTROLLER
    from tsr_planner.planner_params import PARAMS as PLANNER
    from tsr_plant.plant_params import PARAMS as PLANT
    return {"plant": PLANT, "controller": CONTROLLER, "planner": PLANNER}


def _actuator_names() -> tuple:
    from tsr_plant import actuators
    return tuple(p.name for p in actuators.PARAMS if p.name != "actuator_seed")


def _spec_of(node: str, name: str):
    return next(s for s in _tables()[node] if s.name == name)


@dataclasses.dataclass(frozen=True)
class Replanning:
    """Receding-horizon replanning (docs/replanning.md); period 0: plan once."""

    period_s: float = 0.0
    latency_s: float = 0.0
    min_horizon_s: float = 20.0
    wait_s: float = 60.0  # wall time the controller defers its answer at a version's start (ROS runner only)

    @property
    def on(self) -> bool:
        return self.period_s > 0


@dataclasses.dataclass(frozen=True)
class RunSpec:
    scenario: str = "chapter"
    deviation: bool = False  # the chapter's initial deviations (+deviation_length_m, +deviation_angle_deg)
    deviation_length_m: float = _scenario.DEVIATION_LENGTH_M
    deviation_angle_deg: float = math.degrees(_scenario.DEVIATION_ANGLE_RAD)
    plan_model: str = "coupled"  # the model the planner transcribes
    plant_model: str = "coupled"  # the model the plant integrates (beads: the truth plant)
    beads: int | None = None  # beads plant: number of beads (None: the plant's default)
    params: Mapping[str, Any] = dataclasses.field(default_factory=dict)  # every node that declares the name
    plant_params: Mapping[str, Any] = dataclasses.field(default_factory=dict)  # the truth only
    controller_params: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    planner_params: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    controller: str = "coordinated"  # coordinated | traditional | open-loop | attitude-only
    schedule: str = "scheduled"  # theta gain schedule
    rate_hz: float = _scenario.CONTROL_RATE_HZ
    cost: str = "energy"  # plan objective
    tf_s: float | None = None  # fixed plan final time (None: the planner's default)
    min_tension_N: float | None = None  # plan with tension at C >= this (None: unconstrained)
    sensors: Mapping[str, Any] = dataclasses.field(default_factory=dict)  # sensor_noise_std, _bias, _latency_periods
    actuators: Mapping[str, Any] = dataclasses.field(default_factory=dict)  # tsr_plant.actuators errors and faults
    sensor_seed: int = 0
    actuator_seed: int = 0
    replanning: Replanning = Replanning()
    end_time_s: float | None = None  # None: the trajectory's t_f
    plan_file: str | None = None  # fly this saved plan (tsr-plan --out) instead of planning
    approach: str = "chapter"  # the per-state controller (tsr_sil.approaches.APPROACHES)
    capture_tolerance_m: float = 0.5  # a completed run is captured when C ends within this of the capture point

    def __post_init__(self):
        for name in ("params", "plant_params", "controller_params", "planner_params", "sensors", "actuators"):
            value = getattr(self, name)
            if not isinstance(value, Mapping):
                raise SpecError(name, f"must be a mapping of parameter name to value, got {type(value).__name__}")
            object.__setattr__(self, name, FrozenParams(value))
        if isinstance(self.replanning, Mapping):
            object.__setattr__(self, "replanning", Replanning(**self.replanning))
        self._validate()

    # ------------------------------------------------------------------------------------------ validation
    def _validate(self) -> None:
        from tsr_msgs_py.params import ParameterRefused, check_value, check_values
        from tsr_plant import model
        from tsr_plant.plant_core import PLANT_VARIANTS

        def choice(field, allowed):
            if getattr(self, field) not in allowed:
                raise SpecError(field, f"{getattr(self, field)!r} is not one of {list(allowed)}")

        def table(field, node, name, value):
            try:
                return check_value(_spec_of(node, name), value)
            except ParameterRefused as exc:
                raise SpecError(field, str(exc)) from None

        choice("scenario", SCENARIOS)
        choice("approach", tuple(APPROACHES))
        choice("plan_model", model.VARIANTS)
        choice("plant_model", PLANT_VARIANTS)
        choice("controller", CONTROLLER_KINDS)
        choice("schedule", SCHEDULES)
        choice("cost", COSTS)
        if not isinstance(self.deviation, bool):
            raise SpecError("deviation", f"{self.deviation!r} must be true or false")
        rate = self.rate_hz
        lo, hi = _scenario.CONTROL_RATE_RANGE_HZ
        if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not (math.isfinite(rate) and lo <= rate <= hi):
            raise SpecError("rate_hz", f"{rate!r} is outside [{lo:g}, {hi:g}] Hz")
        table("deviation_angle_deg", "plant", "deviation_angle_deg", self.deviation_angle_deg)
        dl = table("deviation_length_m", "plant", "deviation_length_m", self.deviation_length_m)
        if not _scenario.INITIAL_LENGTH_M + dl > 0:
            raise SpecError("deviation_length_m", f"the initial tether length {_scenario.INITIAL_LENGTH_M:g} m + "
                            f"{dl:g} m must stay > 0")
        if self.tf_s is not None:
            table("tf_s", "planner", "tf_s", self.tf_s)
        if self.min_tension_N is not None:
            table("min_tension_N", "planner", "min_tether_tension_N", self.min_tension_N)
        if self.beads is not None:
            table("beads", "plant", "n_beads", self.beads)
            if self.plant_model != "beads":
                raise SpecError("beads", f"{self.beads!r} needs plant_model 'beads' (the {self.plant_model} plant has "
                                "no beads)")
        table("sensor_seed", "plant", "sensor_seed", self.sensor_seed)
        table("actuator_seed", "plant", "actuator_seed", self.actuator_seed)
        for field, names in (("sensors", _SENSOR_NAMES), ("actuators", _actuator_names())):
            bad = sorted(set(getattr(self, field)) - set(names))
            if bad:
                raise SpecError(field, f"unknown name(s) {bad} (allowed: {list(names)})")
            try:
                check_values(_tables()["plant"], dict(getattr(self, field)), "plant parameter")
            except ParameterRefused as exc:
                raise SpecError(field, str(exc)) from None
        self._validate_replanning()
        self._validate_node_values()
        if self.end_time_s is not None:
            table("end_time_s", "plant", "end_time_s", self.end_time_s)
            if not self.end_time_s > 0:
                raise SpecError("end_time_s", f"{self.end_time_s!r} must be > 0 (or None: the plan's t_f)")
        tol = self.capture_tolerance_m
        if isinstance(tol, bool) or not isinstance(tol, (int, float)) or not (math.isfinite(tol) and tol > 0):
            raise SpecError("capture_tolerance_m", f"{tol!r} must be a finite number > 0 m")
        from .approaches import uses_plan
        if not uses_plan(self.approach):  # an approach with its own guidance: no chapter plan, no replanning
            if self.replanning.on:
                raise SpecError("approach", f"{self.approach!r} plans its own guidance: no replanning")
            if self.plan_file is not None:
                raise SpecError("approach", f"{self.approach!r} plans its own guidance: no saved plan")
        if self.plan_file is not None and not isinstance(self.plan_file, str):
            raise SpecError("plan_file", f"{self.plan_file!r} must be a path (string) or None")

    def _validate_replanning(self) -> None:
        from tsr_msgs_py.params import ParameterRefused, check_value

        r = self.replanning
        for attr, node, name in (("period_s", "planner", "replan_period_s"), ("latency_s", "planner", "replan_latency_s"),
                                 ("min_horizon_s", "planner", "replan_min_horizon_s"),
                                 ("wait_s", "controller", "replan_wait_s")):
            try:
                check_value(_spec_of(node, name), getattr(r, attr))
            except ParameterRefused as exc:
                raise SpecError(f"replanning.{attr}", str(exc)) from None
        if r.on and r.period_s < 1.0 / self.rate_hz:
            raise SpecError("replanning.period_s", f"{r.period_s:g} s is below the control period "
                            f"{1.0 / self.rate_hz:g} s")
        if not r.on and r.latency_s != 0:
            raise SpecError("replanning.latency_s", "needs replanning.period_s > 0")
        if r.on and r.latency_s >= r.period_s:
            raise SpecError("replanning.latency_s", f"{r.latency_s:g} must be below period_s {r.period_s:g} s")
        if r.on and self.plan_file is not None:
            raise SpecError("replanning.period_s", "replanning needs the planner: not with a saved plan")

    def _validate_node_values(self) -> None:
        """Each node's values by its table (unknown names refused), then each node's own cross checks."""
        from tsr_msgs_py.params import ParameterRefused, check_values

        tables = _tables()
        declared = {node: {s.name for s in tables[node]} for node in NODES}
        unknown = sorted(n for n in self.params if not any(n in d for d in declared.values()))
        if unknown:
            raise SpecError("params", f"no node declares {unknown}")
        for node in NODES:
            own = getattr(self, f"{node}_params")
            bad = sorted(set(own) - declared[node])
            if bad:
                raise SpecError(f"{node}_params", f"the {node} node does not declare {bad}")
            for field, values in (("params", {k: v for k, v in self.params.items() if k in declared[node]}),
                                  (f"{node}_params", own)):
                try:
                    check_values(tables[node], values, f"{node} parameter")
                except ParameterRefused as exc:
                    raise SpecError(field, str(exc)) from None
        managed = sorted(set(self.plant_params) & set(_PLANT_MANAGED))
        if managed:
            raise SpecError("plant_params", f"{managed} are set by the spec's own fields (plant_model, rate_hz, "
                            "deviation, beads, seeds, end_time_s)")
        set_by_approach = sorted({"approach", "approach_tf_s"} & set(self.controller_params))
        if set_by_approach:
            raise SpecError("controller_params", f"{set_by_approach} are set by --approach and --tf")
        for field in ("params", "controller_params", "planner_params"):  # one control period: rate_hz
            if "control_period_s" in getattr(self, field):
                raise SpecError(field, "control_period_s is set by rate_hz (one period for plant and controller)")
        self._build_checked()

    def _build_checked(self) -> None:
        from tsr_controller.controller_params import controller_from_values, defaults as controller_defaults
        from tsr_planner.planner_params import config_from_values as planner_config, defaults as planner_defaults
        from tsr_plant import actuators, plant_params

        for field, build in (
                ("plant_params", lambda: (plant_params.config_from_values({**plant_params.defaults(),
                                                                           **self.plant_values()}),
                                          actuators.config_from_values({**plant_params.defaults(),
                                                                        **self.plant_values()}))),
                ("controller_params", lambda: controller_from_values({**controller_defaults(),
                                                                      **self.controller_values()})),
                ("planner_params", lambda: planner_config({**planner_defaults(), **self.planner_values()}))):
            try:
                build()
            except (ValueError, TypeError, KeyError) as exc:  # ModelError, PlannerConfigError, ParameterRefused
                raise SpecError(field, str(exc)) from None

    # ------------------------------------------------------------------------------------------ node values
    def _shared(self, node: str) -> dict:
        names = {s.name for s in _tables()[node]}
        return {k: v for k, v in self.params.items() if k in names}

    def plant_values(self) -> dict:
        """The plant-node parameters this run sets (the physics; runner settings such as the lockstep and the
        end time are the runner's)."""
        from tsr_msgs_py.params import check_values

        values = {"model_variant": self.plant_model, "control_period_s": 1.0 / self.rate_hz,
                  "apply_deviation": self.deviation, "deviation_length_m": float(self.deviation_length_m),
                  "deviation_angle_deg": float(self.deviation_angle_deg)}
        if self.beads is not None:
            values["n_beads"] = int(self.beads)
        values.update(self.sensors)
        values.update(self.actuators)
        if self.sensor_seed:
            values["sensor_seed"] = int(self.sensor_seed)
        if self.actuator_seed:
            values["actuator_seed"] = int(self.actuator_seed)
        values.update(self._shared("plant"))
        values.update(self.plant_params)
        return check_values(_tables()["plant"], values, "plant parameter")

    def controller_values(self) -> dict:
        """The controller-node parameters: the --controller kind, schedule, period, replanning, overrides."""
        from tsr_msgs_py.params import check_values

        values = {"gain_schedule": self.schedule, "control_period_s": 1.0 / self.rate_hz}
        if self.controller in ("coordinated", "traditional"):
            values["mode"] = self.controller
        else:  # open-loop applies u* only; attitude-only closes only the phi loop
            values["mode"] = "traditional"
            zeroed = _POSITION_GAINS + (_ATTITUDE_GAINS if self.controller == "open-loop" else ())
            values.update({k: 0.0 for k in zeroed})
        if self.replanning.on:
            r = self.replanning
            values.update(replan_period_s=float(r.period_s), replan_latency_s=float(r.latency_s),
                          replan_min_horizon_s=float(r.min_horizon_s), replan_wait_s=float(r.wait_s))
        values.update(self._shared("controller"))
        values.update(self.controller_params)
        return check_values(_tables()["controller"], values, "controller parameter")

    def planner_values(self) -> dict:
        """The planner-node parameters: model, cost, fixed t_f, tension bound, replanning, overrides."""
        from tsr_msgs_py.params import check_values

        # the planner's wall-time limit (per solve and for starting a refinement) at its maximum: the plan a run
        # flies must not depend on the machine's load; iteration and refinement counts bound the work
        values = {"model": self.plan_model, "cost": self.cost, "max_wall_time_s": 600.0}
        if self.cost == "fuel":  # the fuel plan's refinement needs more than the energy plan's defaults
            values.update(max_refinements=20)
        if self.min_tension_N is not None:
            values["min_tether_tension_N"] = float(self.min_tension_N)
        if self.tf_s is not None:
            values.update(free_tf=False, tf_s=float(self.tf_s))
        if self.replanning.on:
            r = self.replanning
            values.update(replan_period_s=float(r.period_s), replan_latency_s=float(r.latency_s),
                          replan_min_horizon_s=float(r.min_horizon_s))
        values.update(self._shared("planner"))
        values.update(self.planner_params)
        return check_values(_tables()["planner"], values, "planner parameter")

    @property
    def physical_d_m(self) -> float:
        """The true C-B distance d (the metrics' point B)."""
        from tsr_plant import model
        return float(self.plant_values().get("d", model.Params().d))

    # ------------------------------------------------------------------------------------------ core loop
    def plan_spec(self):
        """What the core loop's planner is told (core_loop.PlanSpec)."""
        extra = {k: v for k, v in self.planner_values().items()
                 if k not in ("model", "cost", "min_tether_tension_N", "free_tf", "tf_s")
                 and not k.startswith("replan_")}
        return PlanSpec(model=self.plan_model, tf_s=self.tf_s, min_tension_N=self.min_tension_N, cost=self.cost,
                        params=tuple(sorted(extra.items(), key=lambda kv: kv[0])))

    def loop_config(self):
        """The core loop's configuration (core_loop.LoopConfig)."""
        ctrl = {k: v for k, v in self.controller_values().items() if not k.startswith("replan_")}
        return LoopConfig(plant=self.plant_values(), controller=ctrl, end_time_s=self.end_time_s,
                          approach=self.approach, spec=self)

    # ------------------------------------------------------------------------------------------ round trip
    def to_dict(self) -> dict:
        """JSON-safe: plain dicts, lists, numbers, strings, None."""
        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, Mapping):
                v = {k: (list(x) if isinstance(x, tuple) else x) for k, x in v.items()}
            elif isinstance(v, Replanning):
                v = dataclasses.asdict(v)
            out[f.name] = v
        return json.loads(json.dumps(out, allow_nan=False))

    @classmethod
    def from_dict(cls, data: Mapping) -> "RunSpec":
        if not isinstance(data, Mapping):
            raise SpecError("spec", f"expected a mapping, got {type(data).__name__}")
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise SpecError("spec", f"unknown field(s) {unknown}")
        values = dict(data)
        if "replanning" in values:
            r = values["replanning"]
            if not isinstance(r, (Mapping, Replanning)):
                raise SpecError("replanning", f"expected a mapping, got {type(r).__name__}")
            if isinstance(r, Mapping):
                extra = sorted(set(r) - {f.name for f in dataclasses.fields(Replanning)})
                if extra:
                    raise SpecError("replanning", f"unknown field(s) {extra}")
                values["replanning"] = Replanning(**r)
        return cls(**values)

    @staticmethod
    def fields_of_plant_values(values: Mapping) -> dict:
        """Plant-node parameter values sorted into RunSpec fields: sensors, actuators (errors and faults), the seeds,
        the bead count and the end time have fields of their own; the rest is plant_params."""
        actuator_names = set(_actuator_names())
        fields: dict = {"sensors": {}, "actuators": {}, "plant_params": {}}
        for name, v in values.items():
            if name in _SENSOR_NAMES:
                fields["sensors"][name] = v
            elif name in actuator_names:
                fields["actuators"][name] = v
            elif name in ("sensor_seed", "actuator_seed", "end_time_s"):
                fields[name] = v
            elif name == "n_beads":
                fields["beads"] = v
            else:
                fields["plant_params"][name] = v
        return fields

    def replace(self, **changes) -> "RunSpec":
        return dataclasses.replace(self, **changes)


TIMEOUT_RANGE_S = (1.0, 86400.0)
GRAPH_CHECK_RANGE_S = (0.0, 600.0)


@dataclasses.dataclass(frozen=True)
class RunnerOptions:
    """How `tsr_sil.run` flies a spec (none of it changes the run's numbers)."""

    processes: bool = False  # one OS process per node (ros2 run executables)
    bag: str | None = None  # record the run to this MCAP file
    bag_topics: tuple | None = None  # topics to record (None: all TSR topics)
    quiet: bool = False  # no progress lines on stderr, child nodes' stderr discarded
    timeout_s: float = 600.0  # wall-time limit of the whole run
    graph_check_s: float = 1.0  # wall time to look for TSR nodes already on the domain (0: skip)
    visualization_period_s: float = 0.5  # simulated time between robot pose / tether marker messages (0: every period)
    # fault injection (ROS runner only): a command missing this long [s] of wall time is replaced by the held one
    # (the result then depends on the load); None: the plant waits, a stall fails the run
    hold_command_after_s: float | None = None
    foxglove_port: int | None = None  # serve the run live to Foxglove on this port (0: any free port); None: off

    def __post_init__(self):
        for field, (lo, hi) in (("timeout_s", TIMEOUT_RANGE_S), ("graph_check_s", GRAPH_CHECK_RANGE_S),
                                ("visualization_period_s", (0.0, 1e6))):
            v = getattr(self, field)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and lo <= v <= hi):
                raise SpecError(field, f"{v!r} is outside [{lo:g}, {hi:g}] s")
        h = self.hold_command_after_s
        if h is not None and (isinstance(h, bool) or not isinstance(h, (int, float))
                              or not (math.isfinite(h) and 1e-3 <= h <= 3600.0)):
            raise SpecError("hold_command_after_s", f"{h!r} is outside [0.001, 3600] s")
        p = self.foxglove_port
        if p is not None and (isinstance(p, bool) or not isinstance(p, int) or not 0 <= p <= 65535):
            raise SpecError("foxglove_port", f"{p!r}: expected an integer 0..65535 (0: any free port)")
        if self.bag_topics is not None:
            object.__setattr__(self, "bag_topics", tuple(self.bag_topics))
