"""An approach controller closed through the line-force estimator instead of a load cell at C.

Each control period, in time order:

  u = EstimatedApproach.command(t_ns, nav, deployer)

nav, deployer: what the relative-navigation sensor and the deployer deliver now (tsr_plant.navigation
NavReading / DeployerReading, stamped with their sample times). The adapter steps
tsr_controller.estimator.LineForceEstimator with them and with the thrust the controller itself issued
over the previous period (the robot knows its own command, not what the actuators made of it: scale
errors, misalignment and dropped commands show up in the estimated force, which the law then cancels),
and hands the approach controller the estimate: C's filtered position and velocity, attitude and rate
predicted over the readings' latency, l0, l0_dot, T_P, and line_force_C = the estimated force at C.

Plan prior (on by default): the estimator's force state is the deviation of the line force from the one the
guidance plans (the planned force is passed to it as if it were thrust, and added back to its output), so a
planned change — the end of the tether-aware plan's early braking, 0.3 N to the floor in a few seconds — is
known instead of learnt with the filter's ~1 s lag. Measured (docs/approach.md section 8): without it the lag
makes the robot over-thrust, the tension-regulated reel pays out the extra line, the C end goes slack for 6 s
and snaps (2.2-2.9 N); with it the peaks are 1.1-1.7 N on N = 20 and 40.

Nothing here reads the plant: only the two readings pass in (tests/test_approach_loop.py checks it).
"""
from __future__ import annotations

import dataclasses

import numpy as np

from tsr_plant.model import Params

from ..estimator import EstimatorConfig, LineForceEstimator
from . import controller as ctl
from . import laws
from .inputs import ApproachInputs


def estimator_config(params: Params, period_s: float, **changes) -> EstimatorConfig:
    """The estimator for the robot the controller believes in (mass, d, I_B, d_M, omega) at this period;
    noise figures: the estimator's defaults (the typical navigation sensor, docs/estimation.md)."""
    values = dict(period_s=period_s, mass_kg=params.m_B, cb_offset_m=params.d, inertia_kgm2=params.I_B,
                  attitude_arm_m=params.d_M, omega_radps=params.omega)
    values.update(changes)
    return EstimatorConfig(**values)


def approach_inputs(est, attitude_force=None) -> ApproachInputs:
    """The approach controller's inputs from the estimator's output (tsr_controller.approach_inputs). The reel is
    passive, so a negative pay-out rate is the rate sensor's noise on a stopped reel: read as 0 (it would make the
    inputs invalid and end the flight)."""
    att = None if attitude_force is None else (float(attitude_force[0]), float(attitude_force[1]))
    # the reel only pays out: a negative rate reading is the deployer's noise on a stopped reel (seen at t_f >= 300 s,
    # where the reel stops before t_f; ApproachInputs refuses l0_dot < 0 and the run ended as an invalid state)
    l0_dot = max(float(est.l0_dot), 0.0)
    return ApproachInputs(est.t_s, (float(est.r_C[0]), float(est.r_C[1])), (float(est.v_C[0]), float(est.v_C[1])),
                          est.phi, est.phi_dot, est.l0, l0_dot, est.tension_P,
                          (float(est.force_C[0]), float(est.force_C[1])), att)


class AttitudeForce:
    """The line force the attitude follows: the estimate low-passed (tau_s) and used only where it stands out
    of its own noise (|f| >= gate_sigma * the estimate's 1 sigma); else zero, i.e. the chord direction.

    Why: the line's direction at C turns slowly (the chord at 1e-3-5e-3 rad/s), but the estimate's direction
    at a 0.03 N line carries sigma_f / |f| ~ 0.3 rad of noise (sigma_f ~ 0.01 N), which the 1 rad/s attitude
    loop would chase at full thrust; misaligned by e, the line's torque about B is only d |f| sin e.
    Measured on beads N = 20 at 230 s (docs/approach.md section 8): the attitude thruster's fuel 13.6 N s
    following the raw estimate, 4.9 N s with tau = 5 s, 2.9 N s with the perfect load cell."""

    def __init__(self, period_s: float, tau_s: float = 5.0, gate_sigma: float = 3.0, hold: bool = False):
        self.k = min(1.0, period_s / tau_s) if tau_s > 0 else 1.0
        self.gate_sigma = gate_sigma
        self.f: np.ndarray | None = None
        # hold: below the gate keep the last gated line angle to the chord (a direction, 0.01 N) instead of
        # jumping to the chord direction (docs/approach.md section 15: that jump saturates F_M in a slack stretch)
        self.hold = hold
        self.held: np.ndarray | None = None  # unit direction in the chord's frame

    def update(self, force, cov, r_C) -> np.ndarray:
        """The force to follow, filtered in the chord's frame (along P -> C, across it), so that the chord's own
        turn (known from navigation) passes without the filter's lag; only the line's angle to the chord is
        smoothed."""
        r = np.asarray(r_C, float)
        e_c = r / float(np.hypot(*r))
        e_p = np.array([-e_c[1], e_c[0]])
        force = np.asarray(force, float)
        f_chord = np.array([force @ e_c, force @ e_p])
        self.f = f_chord if self.f is None else self.f + self.k * (f_chord - self.f)
        sigma = float(np.sqrt(max(0.0, 0.5 * np.trace(np.asarray(cov, float)))))
        mag = float(np.hypot(*self.f))
        if mag < self.gate_sigma * sigma:
            if self.hold and self.held is not None:
                return 0.01 * (self.held[0] * e_c + self.held[1] * e_p)
            return np.zeros(2)
        if self.hold and mag > 0:
            self.held = self.f / mag
        return self.f[0] * e_c + self.f[1] * e_p


class EstimatedApproach:
    """An ApproachController fed by the LineForceEstimator; `needs_navigation = True` tells the core loop to
    give it the navigation and deployer readings each period (tsr_sil.core_loop.PeriodInputs)."""

    needs_navigation = True

    def __init__(self, controller: ctl.ApproachController, config: EstimatorConfig | None = None,
                 attitude_tau_s: float = 5.0, attitude_gate_sigma: float = 3.0, plan_prior: bool = True):
        self.controller = controller
        cfg = controller.cfg
        self.estimator = LineForceEstimator(config or estimator_config(cfg.params, cfg.control_period_s))
        # attitude_tau_s = 0 and attitude_gate_sigma = 0: the attitude follows the raw estimate
        self.attitude = AttitudeForce(cfg.control_period_s, attitude_tau_s, attitude_gate_sigma,
                                      hold=getattr(cfg, "attitude_hold", False))
        # plan_prior: the estimator's force state is the deviation from the line force the guidance plans (its
        # planned changes, e.g. the end of the early braking, are then known, not learnt with the filter's lag)
        self.plan_prior = plan_prior
        self._t_prev: float | None = None
        self._last = np.zeros(4)  # the command issued over the previous period [l0_ddot, F_Bx, F_Bz, F_M]
        self.last_estimate = None  # tsr_controller.approach_inputs.ApproachInputs of the last period

    @property
    def mode(self) -> str:
        return self.controller.mode

    @property
    def saturated(self) -> int:
        return self.controller.saturated

    def restart(self) -> None:
        """After a period without usable readings (answered with the safe command, zero thrust): the filter
        starts again from the next readings, as at the first period (it steps once per period, in order)."""
        self.estimator = LineForceEstimator(self.estimator.config)
        self._t_prev, self.last_estimate = None, None
        self._last = np.zeros(4)

    def command(self, t_ns: int, nav, deployer) -> np.ndarray:
        t = t_ns * 1e-9
        thrust = self._last[1:4].copy()
        if self.plan_prior and self._t_prev is not None and self.last_estimate is not None:
            # the planned line force over the previous period, as if the robot's own thrust (body axes)
            f_plan = self.controller.reference.at(self._t_prev + 0.5 * self.controller.cfg.control_period_s)
            thrust[0:2] += laws.body_from_world(f_plan.line_force, self.last_estimate.phi)
        est = self.estimator.step(t, nav, deployer, thrust)
        # plan_start "first-sample": the guidance is planned now from the first estimate (the measured release)
        self.controller.plan_from_measured(t, est.r_C, est.v_C)
        if self.plan_prior:
            f = est.force_C + self.controller.reference.at(t).line_force
            est = dataclasses.replace(est, force_C=f)
        self._t_prev = t
        self.last_estimate = est
        att = self.attitude.update(est.force_C, est.force_C_cov, est.r_C)
        u = np.asarray(self.controller.command(t_ns, approach_inputs(est, att)), dtype=float)
        self._last = u.copy()
        return u


def build(approach: str = "tether-aware", t_f: float = 230.0, estimator: EstimatorConfig | None = None,
          **changes) -> EstimatedApproach:
    """The shipped approach configuration (controller.default_config) closed through the estimator."""
    cfg = ctl.default_config(approach, t_f, **changes)
    return EstimatedApproach(ctl.build(cfg), estimator)


__all__ = ["EstimatedApproach", "build", "estimator_config", "approach_inputs"]
