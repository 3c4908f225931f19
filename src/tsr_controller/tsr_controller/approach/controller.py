"""ApproachController: the per-state decision of an approach, same call shape as tracking.Tracker's.

  u = controller.command(t_ns, inputs)   # inputs: ApproachInputs; u = [l_ddot0, F_Bx, F_Bz, F_M]

The guidance (a `reference` with .at(t) -> laws.Reference and .t_f) is planned once: before the flight from
the scenario's nominal start (plan_start="nominal"), or at the first command from the measured state
(plan_start="first-sample": the dispersed release as the robot measures it, never the truth; planning takes
no simulated time, the loop is lockstep). After t_f it holds the capture point (terminal capture phase).
Bad configuration: ApproachConfigError with the reason. Invalid inputs: the safe command (no thrust, reel
holding its rate) and mode 'invalid_input'.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from tsr_plant import scenario
from tsr_plant.model import Params

from . import laws
from .cw import MinEnergyTransfer, cw_drift

APPROACHES = ("free-flyer", "tether-aware", "straight-line")  # the last: measured, fails (docs/approach.md)
PLAN_STARTS = ("nominal", "first-sample")  # where the guidance is planned from (docs/approach.md section 15)


GUIDANCE_COSTS = ("energy", "fuel")  # guidance.BrakeGuidanceConfig.cost (docs/approach.md section 16)


class ApproachConfigError(ValueError):
    """An approach parameter is not acceptable; the message says why."""


@dataclasses.dataclass(frozen=True)
class ApproachConfig:
    approach: str = "tether-aware"
    t_f: float = 230.0  # capture time [s]
    params: Params = dataclasses.field(default_factory=Params)  # what the controller believes
    control_period_s: float = 0.1
    thrust_max_N: float = 0.2  # per body axis (the plant's limit)
    plan_thrust_max_N: float = 0.15  # |F| the tether-aware guidance may plan with (the rest is for feedback)
    deploy_accel_min: float = scenario.PLANT_LIMITS.deploy_accel_min  # [m/s^2]
    deploy_accel_max: float = scenario.PLANT_LIMITS.deploy_accel_max
    translation_w_rad_s: float = 0.25  # PD natural frequency on C's position error
    translation_zeta: float = 0.9
    attitude_w_rad_s: float = 1.0
    attitude_zeta: float = 0.8
    tension_ref_N: float = 0.05  # reel tension set-point (free-flyer), tension floor (tether-aware)
    reel: laws.ReelGains = dataclasses.field(default_factory=laws.ReelGains)
    min_line_force_N: float = 1e-3  # below this the attitude follows the chord instead of the line
    plan_start: str = "nominal"  # "first-sample": plan at the first command from the measured C state
    attitude_hold: bool = False  # estimator adapter: below its gate the attitude holds the last line angle
    guidance_cost: str = "energy"  # tether-aware guidance: "energy" (integral |F|^2/2) or "fuel" (integral |F|_1)

    def __post_init__(self):
        if self.approach not in APPROACHES:
            raise ApproachConfigError(f"approach {self.approach!r} not in {APPROACHES}")
        if self.plan_start not in PLAN_STARTS:
            raise ApproachConfigError(f"plan_start {self.plan_start!r} not in {PLAN_STARTS}")
        if not isinstance(self.attitude_hold, bool):
            raise ApproachConfigError(f"attitude_hold={self.attitude_hold!r} must be true or false")
        checks = [
            ("t_f", self.t_f, 1.0, 1e5), ("control_period_s", self.control_period_s, 1e-3, 10.0),
            ("thrust_max_N", self.thrust_max_N, 1e-6, 100.0),
            ("plan_thrust_max_N", self.plan_thrust_max_N, 1e-6, 100.0), ("translation_w_rad_s", self.translation_w_rad_s, 1e-4, 5.0),
            ("translation_zeta", self.translation_zeta, 0.05, 5.0), ("attitude_w_rad_s", self.attitude_w_rad_s, 1e-3, 20.0),
            ("attitude_zeta", self.attitude_zeta, 0.05, 5.0), ("tension_ref_N", self.tension_ref_N, 1e-4, 10.0),
            ("reel.k_T", self.reel.k_T, 0.0, 10.0), ("reel.tau_s", self.reel.tau_s, 1e-3, 1e3),
            ("reel.k_v", self.reel.k_v, 0.0, 5.0), ("reel.k_C", self.reel.k_C, 0.0, 1e3),
            ("reel.tau_C_s", self.reel.tau_C_s, 1e-3, 1e3), ("reel.straight_gate_m", self.reel.straight_gate_m, 1e-3, 1e4), ("reel.ceiling_C", self.reel.ceiling_C, 1.0, 1e3),
            ("reel.slack_T_N", self.reel.slack_T_N, 0.0, 10.0),
            ("reel.take_up_mps", self.reel.take_up_mps, 0.0, 10.0),
            ("reel.slack_tau_s", self.reel.slack_tau_s, 1e-2, 1e3),
            ("reel.slack_length_m", self.reel.slack_length_m, 0.0, 1e6),
            ("min_line_force_N", self.min_line_force_N, 0.0, 10.0),
        ]
        if self.reel.tension_C not in laws.TENSION_C_READINGS:
            raise ApproachConfigError(f"reel.tension_C={self.reel.tension_C!r} not in {laws.TENSION_C_READINGS}")
        for name, v, lo, hi in checks:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not lo <= v <= hi:
                raise ApproachConfigError(f"{name}={v!r} must be a number in [{lo:g}, {hi:g}]")
        if self.guidance_cost not in GUIDANCE_COSTS:
            raise ApproachConfigError(f"guidance_cost {self.guidance_cost!r} not in {GUIDANCE_COSTS}")
        if not self.deploy_accel_min < 0 < self.deploy_accel_max:
            raise ApproachConfigError(f"deploy acceleration limits [{self.deploy_accel_min}, {self.deploy_accel_max}] "
                                      "must bracket 0")


class FreeFlyerReference:
    """The issue's baseline guidance: minimum-energy CW transfer of C as a free robot (the line ignored),
    a constant reel tension set-point."""

    def __init__(self, cfg: ApproachConfig, r0, v0, r_f):
        self.cfg, self.t_f = cfg, cfg.t_f
        self.m = cfg.params.m_B
        self.w = cfg.params.omega
        self.transfer = MinEnergyTransfer(np.r_[r0, v0], np.r_[r_f, 0.0, 0.0], cfg.t_f, self.w)
        self.r_f = np.asarray(r_f, float)

    def at(self, t: float) -> laws.Reference:
        r, v, a_c = self.transfer.sample(t)
        if t >= self.t_f:  # hold the capture point: cancel the CW drift at rest
            a_c = -cw_drift(r, v, self.w)
        a = a_c + cw_drift(r, v, self.w)
        rn = float(np.linalg.norm(r))
        vr = float(r @ v) / rn
        range_acc = (float(v @ v) - vr**2) / rn + float(r @ a) / rn
        return laws.Reference(r, v, self.m * a_c, np.zeros(2), self.cfg.tension_ref_N, range_acc)


class ShiftedReference:
    """A reference planned at t0 over the horizon t_f - t0 (its own time from 0), read in absolute time."""

    def __init__(self, reference, t0: float):
        self.inner, self.t0 = reference, float(t0)
        self.t_f = self.t0 + reference.t_f

    def at(self, t: float) -> laws.Reference:
        return self.inner.at(t - self.t0)


def plan_reference(cfg: ApproachConfig, r0, v0, r_f=scenario.CAPTURE_POINT_XZ_M, t0: float = 0.0):
    """The approach's guidance from C at (r0, v0) at time t0 (to the capture point at cfg.t_f)."""
    if t0 > 0.0:
        return ShiftedReference(plan_reference(dataclasses.replace(cfg, t_f=cfg.t_f - t0), r0, v0, r_f), t0)
    if cfg.approach == "free-flyer":
        return FreeFlyerReference(cfg, r0, v0, r_f)
    if cfg.approach == "tether-aware":
        from .guidance import TetherAwareReference
        return TetherAwareReference(cfg, r0, v0, r_f)
    from .guidance_line import StraightLineReference
    return StraightLineReference(cfg, r0, v0, r_f)


def nominal_start():
    """C's position and velocity at the scenario's nominal start (orbital frame, Cartesian) [m, m/s]."""
    from .inputs import cartesian_from_polar
    return cartesian_from_polar(scenario.initial_state(deviation=False))


class ApproachController:
    """reference=None: the guidance is planned at the first command (plan_from_measured) from the measured state."""

    def __init__(self, cfg: ApproachConfig, reference, r_f=scenario.CAPTURE_POINT_XZ_M):
        self.cfg = cfg
        self.reference = reference
        self.r_f = np.asarray(r_f, float)
        self.plan_start_state = None  # (t, r, v) the deferred plan was made from; plan_fallback: why not
        self.plan_fallback: str | None = None
        p = cfg.params
        self.mass = p.m_B
        w = cfg.translation_w_rad_s
        self.k_p, self.k_d = w**2, 2 * cfg.translation_zeta * w
        self.mode = "approach"
        self.saturated = 0  # periods with the translation thrust scaled to the limit
        self.last_reference: laws.Reference | None = None
        self.reel = laws.ReelLaw(cfg.reel, p.m_B, p.mu, cfg.deploy_accel_min, cfg.deploy_accel_max,
                                 cfg.control_period_s, omega=p.omega)
        self.reel.floor_C = cfg.tension_ref_N

    def safe_command(self) -> np.ndarray:
        return np.zeros(4)

    def plan_from_measured(self, t: float, r_C, v_C) -> None:
        """Plan the guidance now (if not planned yet) from C's measured position and velocity at t [s, m, m/s].
        A measured closing range rate is dropped (the plan's passive reel r . r' >= 0 holds at the start);
        if the guidance has no solution from there, it is planned from the nominal start (plan_fallback)."""
        if self.reference is not None:
            return
        from .guidance import GuidanceError
        r, v = np.asarray(r_C, float), np.asarray(v_C, float)
        rv = float(r @ v)
        if rv < 0:
            v = v - rv / float(r @ r) * r
        self.plan_start_state = (float(t), r.copy(), v.copy())
        try:
            self.reference = plan_reference(self.cfg, r, v, self.r_f, max(0.0, float(t)))
        except (GuidanceError, ApproachConfigError) as exc:
            self.plan_fallback = str(exc)
            self.reference = plan_reference(self.cfg, *nominal_start(), self.r_f)

    def command(self, t_ns: int, inp) -> np.ndarray:
        """u = [l_ddot0, F_Bx, F_Bz, F_M] for the inputs measured at t_ns (simulated ns)."""
        problem = inp.check()
        if problem:
            self.mode = "invalid_input"
            return self.safe_command()
        cfg = self.cfg
        t = t_ns * 1e-9
        self.plan_from_measured(t, inp.r_C, inp.v_C)
        ref = self.reference.at(t)
        ff = self.reference.at(t + 0.5 * cfg.control_period_s)  # mid-period feed-forward (zero-order hold)
        ref = dataclasses.replace(ref, thrust_ff=ff.thrust_ff, l0_ddot=ff.l0_ddot)
        self.last_reference = ref
        self.mode = "approach" if t <= self.reference.t_f else "capture"
        f_world = laws.translation_force(inp, ref, self.mass, self.k_p, self.k_d)
        fbx, fbz = laws.body_from_world(f_world, inp.phi)
        fbx, fbz, sat = laws.saturate_direction(fbx, fbz, cfg.thrust_max_N)
        self.saturated += sat
        phi_ref = laws.line_direction_angle(inp, cfg.min_line_force_N)
        r, v = np.asarray(inp.r_C), np.asarray(inp.v_C)
        phi_dot_ref = float(r[0] * -v[1] + r[1] * v[0]) / float(r @ r)  # chord rate theta_dot
        p = cfg.params
        f_m = laws.attitude_thrust(inp, phi_ref, phi_dot_ref, p.I_B, p.d_M, cfg.attitude_w_rad_s, cfg.attitude_zeta)
        f_m = min(max(f_m, -cfg.thrust_max_N), cfg.thrust_max_N)
        l0dd = self.reel.command(inp, ref)
        return np.array([l0dd, fbx, fbz, f_m])


SLACK_REEL = laws.ReelGains(slack_T_N=0.025)  # the slack-aware brake below half the 0.05 N floor (section 15)


def default_config(approach: str = "tether-aware", t_f: float = 230.0, slack_reel: bool = False,
                   straight_line_inertia: bool = False, **changes) -> ApproachConfig:
    """The shipped configuration of an approach: the free-flyer baseline regulates the tension at P only
    (as issue 15 describes it); the tether-aware approach adds the reel's outer loop on the tension at C;
    slack_reel: with the reel's slack-aware brake (SLACK_REEL); straight_line_inertia: the reel set-point also
    carries a straight line's own inertial load (laws.ReelGains.straight_line_inertia, section 14.1)."""
    reel = laws.ReelGains(k_C=0.0) if approach == "free-flyer" else (SLACK_REEL if slack_reel else laws.ReelGains())
    if straight_line_inertia:
        reel = dataclasses.replace(reel, straight_line_inertia=True)
    return ApproachConfig(**{"approach": approach, "t_f": t_f, "reel": reel, **changes})


def build(cfg: ApproachConfig, r0=None, v0=None, r_f=scenario.CAPTURE_POINT_XZ_M) -> ApproachController:
    """The controller with its guidance planned from (r0, v0) (default: the scenario's nominal start, or, with
    cfg.plan_start == "first-sample", deferred to the first command's measured state)."""
    if r0 is None or v0 is None:
        if cfg.plan_start == "first-sample":
            return ApproachController(cfg, None, r_f)
        r0, v0 = nominal_start()
    return ApproachController(cfg, plan_reference(cfg, r0, v0, r_f), r_f)
