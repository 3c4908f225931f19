"""An own-guidance approach (tether-aware, free-flyer) as ONE object for the controller node and the core loop.

  ctrl = from_values(approach, controller-node parameter values)        # tsr_controller.controller_params
  u = ctrl.command(t_ns, nav, deployer)                                  # each period, in time order
  u = ctrl.reject(t_ns)                                                  # a period without usable readings

Both runners build it from the same values (the node: its declared parameters; tsr_sil.approaches: the spec's
controller values), so the decision is the same object in the ROS graph and in the core loop. What the robot
believes (mass, d, I_B, d_M, orbit rate) comes from the controller's physical parameters, never from the plant's.
`ReadingQueue` pairs the lockstep streams: one navigation and one deployer reading per state, in order.
"""
from __future__ import annotations

import collections

import numpy as np

from tsr_plant.physical_params import PHYSICAL_NAMES, model_params

from . import controller as ctl
from .estimated import EstimatedApproach
from .inputs import ApproachInputs

# what the controller node's `approach` parameter may name: base approach and its configuration over
# controller.default_config (the same for the node and the core loop, tsr_sil.approaches)
VARIANTS = {
    # the shipped tether-aware approach (docs/approach.md section 15): the guidance planned at the first command
    # from the measured release, the reel's slack-aware brake, the attitude held below the estimate's gate, and
    # (section 14.1) the reel set-point carrying a straight line's own inertial load, weighted by straightness
    "tether-aware": ("tether-aware", dict(plan_start="first-sample", slack_reel=True, attitude_hold=True,
                                          straight_line_inertia=True)),
    "tether-aware-nominal": ("tether-aware", {}),  # planned once from the scenario's nominal start (before it)
    "free-flyer": ("free-flyer", {}),  # issue 15's baseline
}
APPROACHES = tuple(VARIANTS)
DEFAULT_TF_S = 230.0  # an approach's capture time when none is set (the chapter's t_f)
# the approach controller's modes in the tracking law's vocabulary (the core loop and the node report these)
LOOP_MODES = {"invalid_input": "invalid_state", "approach": "tracking", "capture": "holding_final"}


def approach_values(values: dict) -> dict:
    """The controller-node values an own-guidance controller is built from (a change needs a new one)."""
    return {k: values.get(k) for k in ("approach", "approach_tf_s", "control_period_s", *PHYSICAL_NAMES)}


def from_values(approach: str, values: dict, load_cell: bool = False, **changes) -> "NavigationController":
    """The controller of `approach` (a VARIANTS name) from controller-node parameter values: approach_tf_s
    (capture time), control_period_s and the physical parameters (missing ones: the defaults); changes:
    ApproachConfig fields over the variant's (core-loop variants). ValueError with the reason."""
    if approach not in VARIANTS:
        raise ValueError(f"approach {approach!r} is not an own-guidance approach (known: {', '.join(APPROACHES)})")
    base, variant = VARIANTS[approach]
    cfg = ctl.default_config(base, float(values.get("approach_tf_s", DEFAULT_TF_S)), params=model_params(values),
                             control_period_s=float(values["control_period_s"]), **{**variant, **changes})
    return NavigationController(ctl.build(cfg), load_cell)


class NavigationController:
    """The approach controller closed through the line-force estimator (EstimatedApproach); with `load_cell`
    it reads a PERFECT load cell at C instead (an idealization: the core loop only, it reads the truth)."""

    def __init__(self, approach: ctl.ApproachController, load_cell: bool = False):
        self.approach = approach
        self.estimated = None if load_cell else EstimatedApproach(approach)
        self.load_cell = load_cell
        self.rejected = 0  # periods answered with the safe command for lack of usable readings

    @property
    def mode(self) -> str:
        """tracking (before t_f), holding_final (the capture hold), invalid_state (inputs unusable)."""
        return LOOP_MODES.get(self.approach.mode, self.approach.mode)

    @property
    def estimate(self):
        """The estimator's output of the last period (tsr_controller.approach_inputs.ApproachInputs) or None."""
        return None if self.estimated is None else self.estimated.last_estimate

    def command(self, t_ns: int, nav, deployer, line_force_C=None) -> tuple:
        """u = [l_ddot0, F_Bx, F_Bz, F_M] for the period t_ns from the readings delivered now (NavReading,
        DeployerReading); line_force_C only with load_cell. Raises ModelError (the estimator) for readings
        out of order."""
        if self.estimated is not None:
            return tuple(float(v) for v in self.estimated.command(t_ns, nav, deployer))
        inp = ApproachInputs(t_ns * 1e-9, tuple(nav.r_C), tuple(nav.v_C), nav.phi, nav.phi_dot, deployer.l0,
                             max(0.0, deployer.l0_dot), deployer.tension_P, line_force_C)  # passive reel: noise < 0
        return tuple(float(v) for v in self.approach.command(t_ns, inp))

    def reject(self, t_ns: int) -> tuple:
        """The safe command for a period whose readings were rejected (no thrust, the reel keeps its rate); the
        estimator starts again from the next usable readings (it steps once per period, in order)."""
        self.rejected += 1
        if self.estimated is not None:
            self.estimated.restart()
        return tuple(float(v) for v in self.approach.safe_command())


class ReadingQueue:
    """Lockstep pairing: the plant publishes one navigation and one deployer reading before each state, so the
    k-th state is answered with the k-th reading of each stream, however the three topics interleave on arrival.
    An entry is a reading or the reason it was rejected (str): it still takes its period's place."""

    def __init__(self):
        self.states: collections.deque = collections.deque()
        self.nav: collections.deque = collections.deque()
        self.deployer: collections.deque = collections.deque()

    def ready(self) -> bool:
        return bool(self.states and self.nav and self.deployer)

    def pop(self) -> tuple:
        """(state, nav entry, deployer entry) of the oldest unanswered period (ready() must be true)."""
        return self.states.popleft(), self.nav.popleft(), self.deployer.popleft()

    def waiting(self) -> str:
        """What the oldest state waits for ('' if nothing waits)."""
        if not self.states:
            return ""
        return " and ".join(n for n, q in (("navigation", self.nav), ("deployer", self.deployer)) if not q)


def check_reading_time(what: str, t_s: float, t_state: float, period_s: float) -> str:
    """Why a reading stamped t_s cannot be the one delivered with the state at t_state ('' if it can)."""
    if not np.isfinite(t_s) or t_s > t_state + 1e-9 * period_s:
        return f"{what} reading stamped {t_s:.3f} s is after the state it comes with ({t_state:.3f} s)"
    return ""
