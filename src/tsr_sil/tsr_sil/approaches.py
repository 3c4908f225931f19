"""The registry of approaches: name -> factory(spec, trajectory) -> the per-state controller the core loop asks.

A controller object has `command(t_ns, y) -> u`, or, declaring `needs_navigation = True`,
`command(t_ns, inputs: core_loop.PeriodInputs) -> u` (the navigation and deployer readings, its previous command;
also `needs_load_cell = True`: a perfect load cell at C, an idealization) (y: the measurement received for the state stamped t_ns, a tuple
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


DEFAULT_TF_S = 230.0  # an approach's capture time when the spec sets no tf_s (the chapter's)
HOLD_S = 20.0  # capture hold after t_f: the run ends at t_f + HOLD_S (issue 15's target)


def capture_time_s(spec) -> float:
    """t_f of an approach that plans its own reference: spec.tf_s, else DEFAULT_TF_S."""
    spec = getattr(spec, "spec", None) or spec  # a LoopConfig carries its RunSpec
    tf = getattr(spec, "tf_s", None)
    return float(DEFAULT_TF_S if tf is None else tf)


def end_time_s(spec) -> float:
    return capture_time_s(spec) + HOLD_S


def _approach_config(spec, approach: str, **changes):
    """tsr_controller.approach configuration: t_f, the control period; the robot the controller believes in is
    the nominal one with the spec's shared `params` (never plant_params: those are the truth only)."""
    import dataclasses as dc

    from tsr_controller.approach import controller as ctl
    from tsr_plant.model import Params

    run = getattr(spec, "spec", None) or spec
    names = {f.name for f in dc.fields(Params)}
    believed = {k: float(v) for k, v in dict(getattr(run, "params", {}) or {}).items() if k in names}
    period = 1.0 / float(getattr(run, "rate_hz", 10.0))
    return ctl.default_config(approach, capture_time_s(run), params=Params().replace(**believed),
                              control_period_s=period, **changes)


class NavigationApproach:
    """A tsr_controller.approach controller in the core loop: `needs_navigation` (it receives
    core_loop.PeriodInputs: the navigation and deployer readings, its previous command); with the estimator
    (tether-aware, free-flyer) the line force at C is estimated; with `load_cell` it is a PERFECT load cell at
    C (an idealization: needs_load_cell). Plans its own guidance: it does not use the chapter's trajectory."""

    needs_navigation = True
    uses_plan = False

    def __init__(self, spec, trajectory, approach: str, load_cell: bool = False, **changes):
        from tsr_controller.approach import controller as ctl
        from tsr_controller.approach.estimated import EstimatedApproach

        self.approach = ctl.build(_approach_config(spec, approach, **changes))
        self.estimated = None if load_cell else EstimatedApproach(self.approach)
        self.needs_load_cell = load_cell
        self.trajectory = None
        self.x_ref = None

    @property
    def mode(self) -> str:
        return {"invalid_input": "invalid_state", "approach": "tracking", "capture": "holding_final"}.get(
            self.approach.mode, self.approach.mode)

    def command(self, t_ns: int, inputs) -> tuple:
        if self.estimated is not None:
            return tuple(self.estimated.command(t_ns, inputs.nav, inputs.deployer))
        from tsr_controller.approach.inputs import ApproachInputs
        nav, dep = inputs.nav, inputs.deployer
        inp = ApproachInputs(t_ns * 1e-9, tuple(nav.r_C), tuple(nav.v_C), nav.phi, nav.phi_dot, dep.l0, dep.l0_dot,
                             dep.tension_P, inputs.line_force_C)
        return tuple(self.approach.command(t_ns, inp))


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


def uses_plan(name: str) -> bool:
    """Whether the approach tracks the chapter planner's trajectory (False: it plans its own guidance)."""
    return getattr(APPROACHES.get(name), "uses_plan", True)


def _navigation_factory(approach: str, load_cell: bool = False, **changes):
    def factory(spec, trajectory, **_kwargs):
        return NavigationApproach(spec, trajectory, approach, load_cell, **changes)
    factory.uses_plan = False
    factory.__doc__ = f"{approach}{' with a perfect load cell at C' if load_cell else ' with the estimator'}"
    return factory


register("free-flyer", _navigation_factory("free-flyer"))  # issue 15's baseline, the estimator in the loop
register("tether-aware", _navigation_factory("tether-aware"))  # docs/approach.md, the estimator in the loop
register("tether-aware-fuel", _navigation_factory("tether-aware", guidance_cost="fuel"))  # §11: the L1 (fuel) plan
register("tether-aware-loadcell", _navigation_factory("tether-aware", load_cell=True))  # idealization
