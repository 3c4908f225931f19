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


def approach_values(spec) -> dict:
    """The controller-node parameter values an own-guidance approach is built from (what tsr-sil gives the
    controller node too): the spec's controller values on the table's defaults, its capture time approach_tf_s.
    The robot the controller believes in is the one of these values (never the plant_params: the truth only)."""
    from tsr_controller.controller_params import check, defaults

    run = getattr(spec, "spec", None) or spec  # a LoopConfig carries its RunSpec
    values = defaults()
    values.update(check({k: v for k, v in run.controller_values().items() if k != "use_sim_time"}))
    values["approach_tf_s"] = capture_time_s(run)
    return values


class NavigationApproach:
    """A tsr_controller.approach controller in the core loop: `needs_navigation` (it receives
    core_loop.PeriodInputs: the navigation and deployer readings, its previous command); with the estimator
    (tether-aware, free-flyer) the line force at C is estimated; with `load_cell` it is a PERFECT load cell at
    C (an idealization: needs_load_cell). Plans its own guidance: it does not use the chapter's trajectory.
    The decision is tsr_controller.approach.navigation's, the object the controller node runs."""

    needs_navigation = True
    uses_plan = False

    def __init__(self, spec, trajectory, approach: str, load_cell: bool = False, **changes):
        from tsr_controller.approach import navigation

        self.controller = navigation.from_values(approach, approach_values(spec), load_cell, **changes)
        self.approach = self.controller.approach
        self.estimated = self.controller.estimated
        self.needs_load_cell = load_cell
        self.trajectory = None
        self.x_ref = None

    @property
    def mode(self) -> str:
        return self.controller.mode

    def command(self, t_ns: int, inputs) -> tuple:
        return self.controller.command(t_ns, inputs.nav, inputs.deployer, inputs.line_force_C)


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


def node_approach(name: str) -> str | None:
    """The controller node's `approach` parameter that flies this approach in the ROS graph (tsr_sil.run), or
    None: the core loop only (a perfect load cell at C reads the truth plant, which no node shares)."""
    return getattr(APPROACHES.get(name), "node_approach", "chapter" if name == "chapter" else None)


def _navigation_factory(approach: str, load_cell: bool = False, **changes):
    """changes: ApproachConfig fields over the named configuration (a variant: the core loop only, the
    controller node's parameters do not carry them)."""
    def factory(spec, trajectory, **_kwargs):
        return NavigationApproach(spec, trajectory, approach, load_cell, **changes)
    factory.uses_plan = False
    factory.node_approach = None if load_cell or changes else approach
    factory.__doc__ = f"{approach}{' with a perfect load cell at C' if load_cell else ' with the estimator'}"
    return factory


register("free-flyer", _navigation_factory("free-flyer"))  # issue 15's baseline, the estimator in the loop
# tether-aware (docs/approach.md sections 15, 14.1): planned from the measured release, slack-aware reel brake, attitude
# hold, straight-line inertia in the reel set-point; tether-aware-nominal: planned once from the nominal start
# (sections 8-10); both also in the ROS graph
register("tether-aware", _navigation_factory("tether-aware"))
register("tether-aware-nominal", _navigation_factory("tether-aware-nominal"))
# the fuel-cost (L1) guidance (docs/approach.md section 16): on the shipped approach, and as measured there (nominal start)
register("tether-aware-fuel", _navigation_factory("tether-aware", guidance_cost="fuel"))
register("tether-aware-nominal-fuel", _navigation_factory("tether-aware-nominal", guidance_cost="fuel"))
register("tether-aware-loadcell", _navigation_factory("tether-aware-nominal", load_cell=True))  # idealization (§4)
# the ablations measured in docs/approach.md section 15 (core loop only)
register("tether-aware-first-sample", _navigation_factory("tether-aware-nominal", plan_start="first-sample"))
register("tether-aware-first-sample-slack", _navigation_factory("tether-aware-nominal", plan_start="first-sample",
                                                                slack_reel=True))
register("tether-aware-first-sample-hold", _navigation_factory(  # ablation: no slack-aware brake
    "tether-aware-nominal", plan_start="first-sample", attitude_hold=True))
# = tether-aware as section 15 measured it (its rows' name), without the line-inertia set-point of section 14.1
register("tether-aware-first-sample-slack-hold", _navigation_factory("tether-aware", straight_line_inertia=False))
