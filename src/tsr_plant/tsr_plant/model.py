"""Planar pose-coupled dynamics of a tethered space robot (TSR), one CasADi definition.

Frames and symbols (SI units throughout):
  orbital frame P x_o z_o: origin at the platform P, x along-track, z toward Earth.
  state   x = [l, l_dot, theta, theta_dot, phi, phi_dot]
      l      deployed tether length |PC| [m]
      theta  tether angle from x_o, positive away from Earth (z_C = -l sin theta) [rad]
      phi    robot attitude: angle of x_B (from attachment C to centre of mass B) to x_o [rad]
  input   u = [l_ddot0, F_Bx, F_Bz, F_M]
      l_ddot0  tether deploy acceleration commanded at the platform [m/s^2]
      F_Bx, F_Bz  thrust on the robot along body x_B and z_B, acting at B [N]
      F_M      attitude thrust with arm d_M (torque F_M d_M) [N]
  params  m_B robot mass [kg], I_B robot inertia about y_B [kg m^2], mu tether line density [kg/m],
          d = |CB| [m], d_M attitude thrust arm [m], omega orbit rate [rad/s].

Variants (see README, "Model"):
  coupled  distributed tether mass, derived from the Lagrangian in the Clohessy-Wiltshire frame
           (straight inextensible tether, l_ddot = l_ddot0). Default.
  chapter  eqs. 5.27-5.28 as printed, dimensional typos fixed: the deploy Coriolis terms carry
           2 m_B instead of 2 m_B + mu l (the tether's own Coriolis force is missing).
  rod      massless rod: the chapter's equations with mu = 0 (the chapter's baseline).
"""
from __future__ import annotations

import dataclasses
import functools
import math

import casadi as ca
import numpy as np

VARIANTS = ("coupled", "chapter", "rod")
STATE_NAMES = ("l", "l_dot", "theta", "theta_dot", "phi", "phi_dot")
INPUT_NAMES = ("l_ddot0", "F_Bx", "F_Bz", "F_M")
PARAM_NAMES = ("m_B", "I_B", "mu", "d", "d_M", "omega")

EARTH_GM = 3.986004418e14  # m^3/s^2
EARTH_RADIUS = 6378137.0  # m


def circular_orbit_rate(altitude_m: float) -> float:
    """Mean motion of a circular orbit at the given altitude [rad/s]."""
    return math.sqrt(EARTH_GM / (EARTH_RADIUS + altitude_m) ** 3)


class ModelError(ValueError):
    """A model parameter or variant is not acceptable; the message says why."""


@dataclasses.dataclass(frozen=True)
class Params:
    """Physical parameters, defaults from the chapter's section 5.3."""

    m_B: float = 2.0
    I_B: float = 0.1
    mu: float = 0.0045
    d: float = 0.3
    d_M: float = 0.2
    omega: float = circular_orbit_rate(500e3)

    def __post_init__(self):
        for name in PARAM_NAMES:
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ModelError(f"parameter {name}={value!r} must be a finite number")
        for name in ("m_B", "I_B", "d", "d_M"):
            if getattr(self, name) <= 0:
                raise ModelError(f"parameter {name}={getattr(self, name)} must be > 0")
        if self.mu < 0:
            raise ModelError(f"parameter mu={self.mu} must be >= 0")
        if self.omega < 0:
            raise ModelError(f"parameter omega={self.omega} must be >= 0")

    def vector(self) -> np.ndarray:
        return np.array([getattr(self, n) for n in PARAM_NAMES], dtype=float)

    def replace(self, **changes) -> "Params":
        unknown = set(changes) - set(PARAM_NAMES)
        if unknown:
            raise ModelError(f"unknown model parameter(s) {sorted(unknown)}; known: {PARAM_NAMES}")
        return dataclasses.replace(self, **{k: float(v) for k, v in changes.items()})


def check_variant(variant: str) -> str:
    if variant not in VARIANTS:
        raise ModelError(f"unknown model variant {variant!r}; choose one of {VARIANTS}")
    return variant


def _accelerations(x, u, p, variant):
    """theta_ddot, phi_ddot from the 2x2 system (5.27)-(5.28), corrected per variant."""
    l, l_dot, th, th_dot, ph, ph_dot = (x[i] for i in range(6))
    l_ddot, f_bx, f_bz, f_m = (u[i] for i in range(4))
    m_b, i_b, mu, d, d_m, w = (p[i] for i in range(6))
    if variant == "rod":
        mu = 0.0
    s, c = ca.sin(ph - th), ca.cos(ph - th)
    m_star = m_b + mu * l / 3  # equivalent mass on the theta direction
    # mass whose radial velocity l_dot drives the deploy Coriolis terms in the theta equation
    m_cor = m_b + mu * l / 2 if variant == "coupled" else m_b

    # theta equation divided by l:  m* l th_dd + m_B d c ph_dd = F_theta
    f_theta = (f_bx * s - f_bz * c
               + m_b * (d * s * ph_dot**2 - 2 * w * d * s * ph_dot
                        + 3 * w**2 * d * ca.cos(th) * ca.sin(ph))
               + 2 * m_cor * (w - th_dot) * l_dot
               + 3 * m_star * l * w**2 * ca.sin(th) * ca.cos(th))
    # phi equation:  m_B l d c th_dd + (I_B + m_B d^2) ph_dd = M_phi
    m_phi = (f_m * d_m - f_bz * d
             + m_b * d * (s * l_ddot - 2 * c * l_dot * th_dot - s * l * th_dot**2
                          + 2 * w * c * l_dot + 2 * w * s * l * th_dot)
             + 3 * w**2 * m_b * (d**2 * ca.sin(ph) * ca.cos(ph) + l * d * ca.sin(th) * ca.cos(ph)))
    a11, a12 = m_star * l, m_b * d * c
    a21, a22 = m_b * l * d * c, i_b + m_b * d**2
    det = a11 * a22 - a12 * a21
    th_ddot = (a22 * f_theta - a12 * m_phi) / det
    ph_ddot = (a11 * m_phi - a21 * f_theta) / det
    return th_ddot, ph_ddot


@functools.lru_cache(maxsize=None)
def dynamics(variant: str = "coupled") -> ca.Function:
    """casadi.Function F(x[6], u[4], p[6]) -> xdot[6] for a variant; p ordered as PARAM_NAMES."""
    check_variant(variant)
    x, u, p = ca.SX.sym("x", 6), ca.SX.sym("u", 4), ca.SX.sym("p", 6)
    th_ddot, ph_ddot = _accelerations(x, u, p, variant)
    xdot = ca.vertcat(x[1], u[0], x[3], th_ddot, x[5], ph_ddot)
    return ca.Function(f"tsr_{variant}", [x, u, p], [xdot], ["x", "u", "p"], ["xdot"])


@functools.lru_cache(maxsize=None)
def rk4_step(variant: str = "coupled", substeps: int = 1) -> ca.Function:
    """casadi.Function step(x, u, p, dt) -> x after dt, input held, `substeps` RK4 steps."""
    if int(substeps) < 1:
        raise ModelError(f"substeps={substeps} must be >= 1")
    f = dynamics(variant)
    x, u, p, dt = ca.SX.sym("x", 6), ca.SX.sym("u", 4), ca.SX.sym("p", 6), ca.SX.sym("dt")
    h = dt / substeps
    xk = x
    for _ in range(int(substeps)):
        k1 = f(xk, u, p)
        k2 = f(xk + h / 2 * k1, u, p)
        k3 = f(xk + h / 2 * k2, u, p)
        k4 = f(xk + h * k3, u, p)
        xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function(f"rk4_{variant}_{substeps}", [x, u, p, dt], [xk], ["x", "u", "p", "dt"], ["x_next"])


def _params(params) -> Params:
    if isinstance(params, Params):
        return params
    return Params().replace(**params)


def _as_vector(value, n, what):
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (n,):
        raise ModelError(f"{what} must have {n} elements, got shape {np.shape(value)}")
    return arr


def xdot(x, u, variant: str = "coupled", **params) -> np.ndarray:
    """State derivative as a numpy array of shape (6,); params named as in the chapter."""
    p = _params(params).vector()
    out = dynamics(variant)(_as_vector(x, 6, "x"), _as_vector(u, 4, "u"), p)
    return np.asarray(out, dtype=float).reshape(6)


def point_C(x) -> np.ndarray:
    """Tether attachment point C in the orbital frame, [x, z] (eq. 5.23)."""
    l, th = float(x[0]), float(x[2])
    return np.array([l * math.cos(th), -l * math.sin(th)])


def velocity_C(x) -> np.ndarray:
    """Velocity of C in the orbital frame, [vx, vz] (time derivative of point_C)."""
    l, l_dot, th, th_dot = float(x[0]), float(x[1]), float(x[2]), float(x[3])
    c, s = math.cos(th), math.sin(th)
    return np.array([l_dot * c - l * th_dot * s, -l_dot * s - l * th_dot * c])


def point_B(x, d: float = Params.d) -> np.ndarray:
    """Robot centre of mass B in the orbital frame, [x, z] (eq. 5.19)."""
    ph = float(x[4])
    return point_C(x) + d * np.array([math.cos(ph), -math.sin(ph)])


def body_to_orbital(f_body, phi: float) -> np.ndarray:
    """A body-frame vector [along x_B, along z_B] in the orbital frame [x, z]: R_F(phi) f_body
    (the thrust rotation of `tether_force` and the beads plant)."""
    c, s = math.cos(phi), math.sin(phi)
    fx, fz = float(f_body[0]), float(f_body[1])
    return np.array([fx * c + fz * s, -fx * s + fz * c])


def state_from_point_C(x_c: float, z_c: float) -> tuple[float, float]:
    """Inverse of point_C: (l, theta) of a point C = (x, z) in the orbital frame."""
    return math.hypot(x_c, z_c), math.atan2(-z_c, x_c)


def robot_velocity(x, d: float) -> np.ndarray:
    l, l_dot, th, th_dot, ph, ph_dot = (float(v) for v in x)
    e = np.array([math.cos(th), -math.sin(th)])
    e_th = np.array([-math.sin(th), -math.cos(th)])
    b_ph = np.array([-math.sin(ph), -math.cos(ph)])
    return l_dot * e + l * th_dot * e_th + d * ph_dot * b_ph


def jacobi_integral(x, variant: str = "coupled", **params) -> float:
    """Jacobi integral T2 - U of robot plus deployed tether; conserved when l is constant and u = 0."""
    p = _params(params)
    mu = 0.0 if variant == "rod" else p.mu
    l, l_dot, th, th_dot, ph, ph_dot = (float(v) for v in x)
    v_b = robot_velocity(x, p.d)
    z_b = point_B(x, p.d)[1]
    kinetic = (0.5 * mu * l * l_dot**2 + 0.5 * mu * l**3 / 3 * th_dot**2
               + 0.5 * p.m_B * float(v_b @ v_b) + 0.5 * p.I_B * ph_dot**2)
    tidal = 1.5 * p.omega**2 * (mu * l**3 * math.sin(th) ** 2 / 3 + p.m_B * z_b**2)
    return kinetic - tidal


def angular_momentum(x, variant: str = "coupled", **params) -> float:
    """Angular momentum about P of robot (orbit + spin) plus deployed tether, relative to the orbital frame."""
    p = _params(params)
    mu = 0.0 if variant == "rod" else p.mu
    l, l_dot, th, th_dot, ph, ph_dot = (float(v) for v in x)
    s, c = math.sin(ph - th), math.cos(ph - th)
    return (mu * l**3 / 3 * th_dot
            + p.m_B * (l**2 * th_dot + l * p.d * (th_dot + ph_dot) * c - p.d * l_dot * s + p.d**2 * ph_dot)
            + p.I_B * ph_dot)


@functools.lru_cache(maxsize=None)
def tether_force(variant: str = "coupled") -> ca.Function:
    """casadi.Function (x, u, p) -> [tension, shear] of the tether at C [N], from Newton's law for the robot
    in the CW frame: the tether acts on it with f = m_B A_B - F (A_B: CW maneuvering acceleration of B).
    tension = -f.e (> 0 taut; < 0 the straight tether would have to push: slack); shear = f.e_theta (what the
    straight-line shape implies; a real string carries none)."""
    x, u, p = ca.SX.sym("x", 6), ca.SX.sym("u", 4), ca.SX.sym("p", 6)
    l, l_dot, th, th_dot, ph, ph_dot = (x[i] for i in range(6))
    m_b, d, w = p[0], p[3], p[5]
    th_ddot, ph_ddot = _accelerations(x, u, p, check_variant(variant))
    e, e_th = ca.vertcat(ca.cos(th), -ca.sin(th)), ca.vertcat(-ca.sin(th), -ca.cos(th))
    b, b_ph = ca.vertcat(ca.cos(ph), -ca.sin(ph)), ca.vertcat(-ca.sin(ph), -ca.cos(ph))
    r = l * e + d * b
    v = l_dot * e + l * th_dot * e_th + d * ph_dot * b_ph
    acc = (u[0] - l * th_dot**2) * e + (2 * l_dot * th_dot + l * th_ddot) * e_th + d * (ph_ddot * b_ph - ph_dot**2 * b)
    a_cw = ca.vertcat(acc[0] - 2 * w * v[1], acc[1] + 2 * w * v[0] - 3 * w**2 * r[1])
    thrust = ca.vertcat(u[1] * ca.cos(ph) + u[2] * ca.sin(ph), -u[1] * ca.sin(ph) + u[2] * ca.cos(ph))
    f = m_b * a_cw - thrust
    return ca.Function(f"tether_force_{variant}", [x, u, p], [ca.vertcat(-ca.dot(f, e), ca.dot(f, e_th))],
                       ["x", "u", "p"], ["tension_shear"])


def tether_force_at_C(x, u, variant: str = "coupled", **params) -> tuple[float, float]:
    """(tension, shear) of the tether at C [N]; see `tether_force`."""
    out = np.asarray(tether_force(variant)(_as_vector(x, 6, "x"), _as_vector(u, 4, "u"), _params(params).vector()))
    return float(out[0, 0]), float(out[1, 0])
