"""What the core loop is told: `PlanSpec` (the planner's nominal configuration, with the plan-cache key) and
`LoopConfig` (plant- and controller-node values of one run). Both are made from a RunSpec
(RunSpec.plan_spec / RunSpec.loop_config); plain data, no ROS."""
from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path


@dataclasses.dataclass(frozen=True)
class PlanSpec:
    """What the planner is told (the nominal configuration): planner-node parameter values."""

    model: str = "coupled"
    tf_s: float | None = None  # None: the planner's default (fixed 230 s)
    min_tension_N: float | None = None
    trajectory_dt_s: float = 1.0  # the planner node's resampling of the published trajectory
    cost: str = "energy"
    params: tuple = ()  # further planner-node values, sorted (name, value) pairs (RunSpec.plan_spec)

    def node_values(self) -> dict:
        values = {"model": self.model, "cost": self.cost}
        values.update({k: (list(v) if isinstance(v, tuple) else v) for k, v in self.params})
        if self.min_tension_N is not None:
            values["min_tether_tension_N"] = float(self.min_tension_N)
        if self.tf_s is not None:
            values.update(free_tf=False, tf_s=float(self.tf_s))
        values["trajectory_dt_s"] = float(self.trajectory_dt_s)
        return values

    def key(self) -> str:
        """Digest of the spec and of the planner's and model's source code (a changed planner re-plans)."""
        text = json.dumps(dataclasses.asdict(self), sort_keys=True) + _code_digest()
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def _code_digest() -> str:
    import tsr_planner
    import tsr_plant

    h = hashlib.sha256()
    for pkg in (tsr_planner, tsr_plant):
        for path in sorted(Path(pkg.__file__).parent.glob("*.py")):
            h.update(path.name.encode())
            h.update(path.read_bytes())
    return h.hexdigest()


@dataclasses.dataclass(frozen=True)
class LoopConfig:
    """One closed-loop run: plant-node and controller-node parameter overrides (names as the nodes declare
    them, plus the sensor / actuator / initial-rate names of tsr_plant.actuators and the sensor contract)."""

    plant: dict = dataclasses.field(default_factory=dict)
    controller: dict = dataclasses.field(default_factory=dict)
    end_time_s: float | None = None  # None: the trajectory's t_f (as tsr-sil)
    approach: str = "chapter"  # the per-state controller (tsr_sil.approaches)
    spec: object = None  # the RunSpec this configuration was made from (RunSpec.loop_config), if any

    def controller_values(self) -> dict:
        return dict(self.controller)
