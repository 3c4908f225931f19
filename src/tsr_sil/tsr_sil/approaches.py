"""The registry of approaches: name -> factory(spec, trajectory) -> the per-state controller the core loop asks.

A controller object has `command(t_ns, y) -> u` (y: the measurement received for the state stamped t_ns, a tuple
of 6 floats; u: 4 floats, [l_ddot0, F_Bx, F_Bz, F_M]) and may have:
  mode            the last decision's mode (tsr_controller.tracking: tracking, holding_final, waiting,
                  invalid_state); "invalid_state" ends the run as diverged
  trajectory, set_trajectory(trajectory)   needed for periodic replanning (new versions are handed over)
`spec` is the RunSpec (or the core loop's LoopConfig made from it): `spec.controller_values()` gives the
controller-node parameter values. Register another approach with `register("name", factory)` before a RunSpec
names it (RunSpec.approach is validated against this dict).
"""
from __future__ import annotations

from typing import Callable

NS = 1_000_000_000


class ChapterApproach:
    """The chapter's tracking law (tsr_controller.tracking.Tracker, the controller node's own decision)."""

    def __init__(self, spec, trajectory):
        from tsr_controller.controller_params import check, controller_from_values, defaults
        from tsr_controller.tracking import Tracker

        values = defaults()
        values.update(check({k: v for k, v in spec.controller_values().items() if k != "use_sim_time"}))
        self.tracker = Tracker(controller_from_values(values), values["control_period_s"], values["safe_deploy_accel"])
        if trajectory is not None:
            self.tracker.set_trajectory(trajectory)
        self._decide = self.tracker.decide_fast
        self.mode = "waiting"
        self.x_ref = None

    @property
    def trajectory(self):
        return self.tracker.trajectory

    def set_trajectory(self, trajectory) -> None:
        self.tracker.set_trajectory(trajectory)

    def command(self, t_ns: int, y: tuple) -> tuple:
        t = t_ns // NS + (t_ns % NS) * 1e-9  # tracking.stamp_time: the float the subscriber sees
        u, self.mode, _sat, self.x_ref = self._decide(t, y)
        return u


APPROACHES: dict[str, Callable] = {"chapter": ChapterApproach}


def register(name: str, factory: Callable) -> None:
    """Add an approach (a factory(spec, trajectory) -> controller object, see the module doc)."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"approach name {name!r} must be a non-empty string")
    APPROACHES[name] = factory


def make(spec, trajectory, **kwargs):
    """The controller object of spec.approach for `trajectory`."""
    try:
        factory = APPROACHES[spec.approach]
    except KeyError:
        raise ValueError(f"approach {spec.approach!r} is not registered (known: {sorted(APPROACHES)})") from None
    return factory(spec, trajectory, **kwargs)
