"""The three laws of an approach: translation of C (Cartesian), attitude along the line, reel tension.

All pure functions/classes on ApproachInputs-like values, SI units; no plant internals."""
from __future__ import annotations

import dataclasses
import math

import numpy as np


@dataclasses.dataclass(frozen=True)
class Reference:
    """What the guidance asks for at one time (orbital frame)."""

    r: np.ndarray  # C position [m]
    v: np.ndarray  # C velocity [m/s]
    thrust_ff: np.ndarray  # thrust feed-forward, world x, z [N]
    line_force: np.ndarray  # line force on the robot at C the plan expects, world [N] (0: the plan ignores it)
    tension_P: float  # tension set-point at the reel [N]
    l0_ddot: float  # deploy acceleration feed-forward [m/s^2]


def body_from_world(f_world, phi: float) -> tuple[float, float]:
    """Thrust in body axes (F_Bx, F_Bz) for a world force: the inverse of R(phi) (docs/truth_plant.md)."""
    c, s = math.cos(phi), math.sin(phi)
    return c * f_world[0] - s * f_world[1], s * f_world[0] + c * f_world[1]


def saturate_direction(fx: float, fz: float, limit: float) -> tuple[float, float, bool]:
    """Scale (fx, fz) so that each |component| <= limit, keeping its direction; (fx, fz, saturated)."""
    m = max(abs(fx), abs(fz))
    if m <= limit:
        return fx, fz, False
    k = limit / m
    return fx * k, fz * k, True


def translation_force(inp, ref: Reference, mass: float, k_p: float, k_d: float) -> np.ndarray:
    """World thrust: feed-forward + PD on C's Cartesian error, the measured line force replaced by the
    planned one (with no measurement the planned line force is assumed)."""
    e = np.asarray(inp.r_C) - ref.r
    e_dot = np.asarray(inp.v_C) - ref.v
    f = ref.thrust_ff - mass * (k_p * e + k_d * e_dot)
    if inp.line_force_C is not None:
        f = f - (np.asarray(inp.line_force_C) - ref.line_force)
    return f


def line_direction_angle(inp, min_force: float) -> float:
    """Attitude that puts x_B along the line at C: the direction opposite to the line force; the chord
    direction P -> C when the line force is not measured or below min_force [rad]. The force followed is
    inp.attitude_force_C when given (an estimator's smoothed estimate), else inp.line_force_C."""
    force = getattr(inp, "attitude_force_C", None)
    force = inp.line_force_C if force is None else force
    if force is not None:
        fx, fz = force
        if math.hypot(fx, fz) >= min_force:
            return math.atan2(fz, -fx)  # b(phi) = -f/|f| = (cos phi, -sin phi)
    x, z = inp.r_C
    return math.atan2(-z, x)


def wrap_near(angle: float, near: float) -> float:
    """angle + 2 pi k closest to near."""
    return angle + 2 * math.pi * round((near - angle) / (2 * math.pi))


def attitude_thrust(inp, phi_ref: float, phi_dot_ref: float, inertia: float, arm: float, w_n: float,
                    zeta: float) -> float:
    """F_M of a PD law on the attitude: I (phi'' ) = -I (w^2 e + 2 zeta w e') [N]."""
    e = inp.phi - wrap_near(phi_ref, inp.phi)
    e_dot = inp.phi_dot - phi_dot_ref
    return -inertia * (w_n**2 * e + 2 * zeta * w_n * e_dot) / arm


@dataclasses.dataclass(frozen=True)
class ReelGains:
    """Reel tension law (a brake with a tension set-point), see ReelLaw."""

    k_T: float = 1.0  # tension gain: 1 N of tension error changes the deceleration of the line mass by k_T N
    k_v: float = 0.0  # [1/s] pay-out rate pulled toward C's range rate (limits the line piling up in a bow)
    k_C: float = 10.0  # raise of the reel set-point per N that the measured tension at C lies below the floor
    ceiling_C: float = 4.0  # above ceiling_C x max(floor, planned T_C) the same loop lowers the set-point
    tau_C_s: float = 5.0  # low-pass time constant of the tension at C seen by that outer loop [s]
    tau_s: float = 1.0  # low-pass time constant of the measured reel tension [s] (keeps the law below the
    #                     line's axial modes, >= 6 rad/s here)
    tension_C: str = "by_shape"  # what the outer loop reads as the tension at C, see tension_at_C
    straight_gate_m: float = 1.0  # paid-out length beyond the chord at which the line counts as bowed [m]
    straight_line_inertia: bool = False  # reel set-point + the straight line's own inertial load, weighted by
    #                                      straightness (see ReelLaw)

    # slack-aware brake (off when slack_T_N = 0): while the line is short (l0 < slack_length_m: straight, as in
    # the guidance's braking) and the filtered reel tension is below slack_T_N, the line is slack and the tension
    # error says nothing about how fast the slack closes; the reel then pays out at C's measured range rate
    # minus take_up_mps (feed-forward: the planned range acceleration; time constant slack_tau_s), so the line
    # comes taut at take_up_mps relative speed instead of at whatever the robot and the reel made of it (a snap
    # ~ v sqrt(k m), k = EA / l). Its tension filter starts at the planned tension (docs/approach.md section 15)
    slack_T_N: float = 0.0
    slack_length_m: float = 300.0
    take_up_mps: float = 0.02
    slack_tau_s: float = 1.0


TENSION_C_READINGS = ("magnitude", "along_chord", "by_shape")


def tension_at_C(line_force_C, r_C, l0: float, reading: str, straight_gate_m: float = 1.0) -> float:
    """The tension at C the reel's outer loop regulates [N], from the line force on the robot at C (world).

    magnitude:   |f| (sign-blind: a line that pushes the robot reads as taut).
    along_chord: -f . e, e = r_C / |r_C|: the line's pull toward P along the chord, negative when it pushes.
                 A string cannot push, but a straight rigid line (the design model) carries compression, and
                 compression at C is line material overtaking the robot: the reel must brake harder; the
                 sign-blind reading takes it for tension and lets the line run on (docs/approach.md section 14).
    by_shape:    along_chord where the line is straight, magnitude where it bows, judged by the paid-out length
                 l0 against the chord |PC|: weight w = clip(1 - (l0 - |PC|) / straight_gate_m, 0, 1) on the chord
                 reading. A straight line lies on the chord, so its axial force is -f . e (any across-chord part
                 is the rigid line's shear); a bowed string carries no shear, so its force at C lies along the
                 string and |f| is its tension."""
    if reading == "magnitude":
        return math.hypot(*line_force_C)
    r = np.asarray(r_C, float)
    rn = float(np.linalg.norm(r))
    along = -float(np.dot(line_force_C, r)) / rn
    if reading == "along_chord":
        return along
    w = straightness(l0, rn, straight_gate_m)
    return w * along + (1.0 - w) * math.hypot(*line_force_C)


def straightness(l0: float, chord: float, straight_gate_m: float) -> float:
    """1 where the paid-out length l0 equals the chord |PC| (a straight line), falling to 0 at straight_gate_m of
    extra length (a bowed line) [-]."""
    return min(1.0, max(0.0, 1.0 - (l0 - chord) / straight_gate_m))


def straight_line_inertia_load(inp, l0_ddot: float, mu: float, omega: float) -> float:
    """T_P - T_C of a straight line of density mu paid out to l0 and turning with the chord P -> C, while the reel
    accelerates it at l0_ddot [N]: mu (-l0'' l0 + (th'^2 - 2 w th' + 3 w^2 sin^2 th) l0^2 / 2), the line's own
    inertia, Coriolis and tidal load (the design model's radial equation, tsr_plant Plant.tether_state)."""
    r, v = np.asarray(inp.r_C, float), np.asarray(inp.v_C, float)
    rr = float(r @ r)
    th_dot = float(r[1] * v[0] - r[0] * v[1]) / rr
    sin_th = -float(r[1]) / math.sqrt(rr)
    l0 = inp.l0
    return mu * (-l0_ddot * l0 + (th_dot**2 - 2 * omega * th_dot + 3 * omega**2 * sin_th**2) * l0**2 / 2)


class ReelLaw:
    """l0'' = ff + k_T (T_f - T_ref) / m,  m = m_B + mu l0 (what the reel decelerates, robot and line).

    Below the line's axial modes the stiff line makes the reel kinematic: l0'' sets the deceleration of the
    paid-out system and the tension follows; so the feed-forward is the planned deploy acceleration and the
    tension error, seen through a first-order filter T_f, corrects it proportionally. Never reel-in.

    straight_line_inertia: where the line is straight (paid-out length = chord), the reel's load cell also carries
    the force that decelerates the paid-out line itself (6 kg at 1.4 km): T_P = T_C + straight_line_inertia_load.
    Regulating T_P to T_C* then fights the planned braking (the law pays out to shed the line's own inertial load,
    measured on the coupled plant: the reel brakes at 2/3 of the plan); with the option the set-point carries that
    load, weighted by straightness (a bowed line's inertial load does not reach the reel the same way)."""

    def __init__(self, gains: ReelGains, m_B: float, mu: float, lower: float, upper: float, period: float,
                 omega: float = 0.0):
        self.g, self.m_B, self.mu, self.omega = gains, m_B, mu, omega
        self.lower, self.upper, self.period = lower, upper, period
        self.t_filtered: float | None = None
        self.t_c_filtered: float | None = None
        self.floor_C = 0.0  # tension floor at C for the outer loop [N] (set by the controller)
        self.slack = False  # the last command was the slack-aware brake's
        self.slack_filtered: float | None = None  # the reel tension low-passed for the slack test [N]

    def command(self, inp, ref: Reference) -> float:
        t_p = inp.tension_P
        if self.t_filtered is None:
            self.t_filtered = t_p
        else:
            self.t_filtered += (t_p - self.t_filtered) * min(1.0, self.period / self.g.tau_s)
        m = self.m_B + self.mu * inp.l0
        t_ref = ref.tension_P
        if self.g.straight_line_inertia:
            w = straightness(inp.l0, float(np.hypot(*inp.r_C)), self.g.straight_gate_m)
            t_ref += w * straight_line_inertia_load(inp, ref.l0_ddot, self.mu, self.omega)
        if self.g.k_C and inp.line_force_C is not None:
            # a slack C end means line material is overtaking the robot: brake the line harder at the reel
            t_c = tension_at_C(inp.line_force_C, inp.r_C, inp.l0, self.g.tension_C, self.g.straight_gate_m)
            if self.t_c_filtered is None:
                self.t_c_filtered = t_c
            self.t_c_filtered += (t_c - self.t_c_filtered) * min(1.0, self.period / self.g.tau_C_s)
            t_ref += self.g.k_C * max(0.0, self.floor_C - self.t_c_filtered)
            # a line pulling the robot harder than its thrust should fight: pay out
            ceiling = self.g.ceiling_C * max(self.floor_C, float(np.hypot(*ref.line_force)))
            t_ref -= self.g.k_C * max(0.0, self.t_c_filtered - ceiling)
        a = ref.l0_ddot + self.g.k_T * (self.t_filtered - t_ref) / m
        if self.g.k_v:
            r = np.asarray(inp.r_C)
            a += self.g.k_v * (float(np.dot(r, inp.v_C)) / float(np.linalg.norm(r)) - inp.l0_dot)
        if self.g.slack_T_N:
            if self.slack_filtered is None:
                self.slack_filtered = ref.tension_P  # not slack before the first reading says so
            self.slack_filtered += (t_p - self.slack_filtered) * min(1.0, self.period / self.g.tau_s)
            self.slack = self.slack_filtered < self.g.slack_T_N and inp.l0 < self.g.slack_length_m
        if self.slack:  # a slack (short, straight) line: pay out at C's range rate minus the take-up rate
            r = np.asarray(inp.r_C)
            range_rate = float(np.dot(r, inp.v_C)) / float(np.linalg.norm(r))
            a = ref.l0_ddot + (range_rate - self.g.take_up_mps - inp.l0_dot) / self.g.slack_tau_s
        a = min(max(a, self.lower), self.upper)
        return max(a, -inp.l0_dot / self.period)  # a passive reel: the rate stays >= 0
