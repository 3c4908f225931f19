"""Lumped-mass ("beads") tether plant: a deploying elastic string of point masses in the CW frame.

Geometry and symbols follow `model` (orbital frame P x z: x along-track, z toward Earth; C attachment,
B robot centre, phi attitude, b(phi) = (cos phi, -sin phi) = x_B).  Full derivation, the inflow
scheme and the numbers behind the integrator choice: docs/truth_plant.md.

Nodes, from the platform outward:  P (fixed, origin) - bead 0 (the *reel bead*, newest) - bead 1 -
... - bead k-1 (oldest) - C (robot).  Segment 0 (P - reel node) is the *reel segment*: its unstrained
length L_r grows with the paid-out length l0 (L_r' = l0_dot); every other segment has the nominal
unstrained length L_nom = reference_length / (n_beads + 1).  With no bead yet (k = 0) the reel
segment runs from P straight to C.  Segments are strings: tension
    T = EA * max(0, eps + alpha * eps_dot) if eps > 0 else 0,   eps = |segment| / L - 1
(Kelvin-Voigt, eq. 5.6/5.9), so they go slack, buckle and snap taut again.

Mass: interior beads carry half of each adjacent segment (mu L_nom), C carries half of the last segment
(m_C, a point mass of the robot body at C), the reel node carries BETA of the reel segment plus half of
its outer segment, and the remaining (1 - BETA) mu L_r lies at P (the *reservoir*, at rest, no angular
momentum).  Paid-out material enters at P with the exit velocity of the line (l0_dot along the reel
segment); the reel node's share is accreted momentum-correctly: m v' = F + m_dot (w - v), w = l0_dot r/L_r
(radial, so it brings no angular momentum about P).  When L_r reaches 2 L_nom a new reel bead is split
off the reel segment at unstrained distance L_nom from the old reel node, on the chord, with the
velocity the straight segment's material has there (linear interpolation between the exit velocity
at P and the old reel node).  BETA = 5/14 is the unique share for which that split conserves the
angular momentum about P exactly when L_r = 2 L_nom (a tiny tangential correction makes it exact
for the L_r slightly above 2 L_nom at which the split happens); the mass is conserved exactly:
    total tether mass = reservoir + beads + m_C = mu * l0 at all times.

Integration (per control period, one CasADi call through the buffer interface): `substeps` steps of a
semi-implicit (IMEX) symplectic Euler: gravity gradient, Coriolis, thrust, inflow and the geometric
(transverse) part explicit; the stiff axial spring-damper of every segment implicit (backward Euler
in the strain along the segment direction frozen at the step start), which is a tridiagonal solve for
the segment tensions (Thomas algorithm, O(N)); tension >= 0 via a two-pass active set.  The robot
enters the tridiagonal system through its 2x2 effective inverse mass at C (translation + rotation).
Size: ~530 lines, the string's equations, inflow and integrator together (they share the state layout).
"""
from __future__ import annotations

import dataclasses
import functools
import math

import casadi as ca
import numpy as np

from .integrator import BufferedFunction as Buffered
from .model import ModelError, Params

BETA = 5.0 / 14.0  # reel node's share of the reel segment's mass (angular-momentum-exact splits)
KEVLAR_E_PA = 100e9
KEVLAR_RHO = 1440.0
DEFAULT_EA_N = KEVLAR_E_PA * Params.mu / KEVLAR_RHO  # 3.125e5 N: a Kevlar line of 4.5 g/m
MAX_BEADS = 400


@dataclasses.dataclass(frozen=True)
class TetherConfig:
    """Parameters of the lumped-mass tether (SI units); validated with the reason on error."""

    EA_N: float = DEFAULT_EA_N  # axial stiffness E A [N]
    alpha_s: float = 0.01  # Kelvin-Voigt damping coefficient alpha (N_D = alpha EA eps_dot) [s]
    n_beads: int = 20  # beads on the reference length (N)
    reference_length_m: float = 1414.2  # length on which n_beads beads sit (capture range) [m]
    substeps: int = 20  # integration steps per control period (h = 5 ms at 0.1 s)
    max_beads: int = 0  # capacity if the line pays out beyond the reference length; 0: 2 n_beads + 2

    def __post_init__(self):
        for name in ("EA_N", "alpha_s", "reference_length_m"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ModelError(f"tether {name}={v!r} must be a finite number")
        if not self.EA_N > 0:
            raise ModelError(f"tether EA_N={self.EA_N} must be > 0 (a string has axial stiffness)")
        if self.EA_N > 1e10:
            raise ModelError(f"tether EA_N={self.EA_N} is absurd (> 1e10 N)")
        if self.alpha_s < 0:
            raise ModelError(f"tether damping alpha_s={self.alpha_s} must be >= 0 (negative damping adds energy)")
        if self.alpha_s > 10:
            raise ModelError(f"tether damping alpha_s={self.alpha_s} s is absurd (> 10 s)")
        if not self.reference_length_m > 0:
            raise ModelError(f"tether reference_length_m={self.reference_length_m} must be > 0")
        for name, lo, hi in (("n_beads", 1, 200), ("substeps", 1, 10000), ("max_beads", 0, MAX_BEADS)):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v:
                raise ModelError(f"tether {name}={v!r} must be an integer")
            if not lo <= int(v) <= hi:
                raise ModelError(f"tether {name}={v} must be in [{lo}, {hi}]")
            object.__setattr__(self, name, int(v))
        if self.max_beads and self.max_beads < self.n_beads:
            raise ModelError(f"tether max_beads={self.max_beads} must be >= n_beads={self.n_beads}")

    @property
    def nominal_segment_m(self) -> float:
        return self.reference_length_m / (self.n_beads + 1)

    @property
    def capacity(self) -> int:
        return self.max_beads or 2 * self.n_beads + 2


# ------------------------------------------------------------------------------------------------
# the symbolic substep
def _cw(r, v, w):
    """c(r, v) with m (a + c) = F: the CW frame's Coriolis and gravity-gradient terms (eq. 5.13)."""
    return ca.vertcat(-2 * w * v[1], 2 * w * v[0] - 3 * w**2 * r[1])


def _cross(a, b):
    return a[0] * b[1] - a[1] * b[0]


def _substep_exprs(k: int, s, q):
    """One IMEX step of the chain with k beads. s: state (4k + 9), q: parameters. Returns (s+, T+)."""
    rb = [s[2 * j:2 * j + 2] for j in range(k)]
    vb = [s[2 * k + 2 * j:2 * k + 2 * j + 2] for j in range(k)]
    o = 4 * k
    r_c, v_c, ph, ph_dot, l_r, ld0, m_reel = s[o:o + 2], s[o + 2:o + 4], s[o + 4], s[o + 5], s[o + 6], s[o + 7], s[o + 8]
    m_fixed = [q[j] for j in range(max(k - 1, 0))]  # beads 1..k-1
    oq = max(k - 1, 0)
    m_c_fixed = q[oq]
    u = q[oq + 1:oq + 5]
    ea, alpha, w, m_b, i_b, d, d_m, mu, beta, h = (q[oq + 5 + i] for i in range(10))

    # reel: a passive deployer pays out but cannot reel in (l0_dot >= 0)
    ld0_new = ca.fmax(0.0, ld0 + h * u[0])
    l_r_new = l_r + h * ld0_new
    m_dot = beta * mu * ld0_new
    m_reel_new = m_reel + h * m_dot
    masses = ([m_reel_new] + m_fixed) if k >= 1 else []
    m_c_old = m_reel if k == 0 else m_c_fixed
    m_c = m_reel_new if k == 0 else m_c_fixed

    # robot: rigid body of m_B at B = C + d b and m_C at C, inertia I_B about B, stepped about its
    # centre of mass G = C + lam b (so that the discrete angular momentum about P is exact)
    b = ca.vertcat(ca.cos(ph), -ca.sin(ph))
    bp = ca.vertcat(-ca.sin(ph), -ca.cos(ph))
    m0 = m_b + m_c_old
    lam0 = m_b * d / m0
    r_g0, v_g0 = r_c + lam0 * b, v_c + lam0 * ph_dot * bp
    i_g0 = i_b + m_b * (d - lam0) ** 2 + m_c_old * lam0**2
    m_tot = m_b + m_c
    lam = m_b * d / m_tot
    i_g = i_b + m_b * (d - lam) ** 2 + m_c * lam**2
    nodes_r = [ca.DM.zeros(2)] + rb + [r_c]
    w_exit = ld0_new * nodes_r[1] / l_r_new  # velocity of the line leaving the reel (radial)
    if k == 0:  # the robot is the reel node: accrete h m_dot at C, arriving with w_exit (impulse)
        dm = m_c - m_c_old
        r_g = r_c + lam * b
        v_g = (m0 * v_g0 + dm * w_exit) / m_tot
        ph_dot1 = (i_g0 * ph_dot - m0 * _cross(r_g0, v_g0) - dm * _cross(r_c, w_exit)
                   + m_tot * _cross(r_g, v_g)) / i_g
    else:
        r_g, v_g, ph_dot1 = r_g0, v_g0, ph_dot
    v_c1 = v_g - lam * ph_dot1 * bp
    v_b = v_g + (d - lam) * ph_dot1 * bp
    r_b = r_c + d * b
    thrust = ca.vertcat(u[1] * ca.cos(ph) + u[2] * ca.sin(ph), -u[1] * ca.sin(ph) + u[2] * ca.cos(ph))
    cw_c, cw_b = -m_c * _cw(r_c, v_c1, w), -m_b * _cw(r_b, v_b, w)
    a_g = (thrust + cw_c + cw_b) / m_tot
    ph_dd = ((d - lam) * ca.dot(bp, thrust + cw_b) - lam * ca.dot(bp, cw_c) + u[3] * d_m) / i_g

    def w_c(f):  # velocity change of C per impulse f at C (translation + rotation about G)
        return f / m_tot + (lam**2 / i_g) * ca.dot(bp, f) * bp

    # free-flight (no tension) velocities
    f_in_reel = m_dot * (w_exit - vb[0]) if k >= 1 else None
    vb_star = []
    for j in range(k):
        a = -_cw(rb[j], vb[j], w)
        if j == 0:
            a = a + f_in_reel / masses[0]
        vb_star.append(vb[j] + h * a)
    v_g_star = v_g + h * a_g
    ph_dot_star = ph_dot1 + h * ph_dd
    v_c_star = v_g_star - lam * ph_dot_star * bp
    nodes_v = [ca.DM.zeros(2)] + vb_star + [v_c_star]

    # segments i = 0..k: node i -> node i+1
    n_seg = k + 1
    taus, ells, big_l, a_coef, b_coef, g_star = [], [], [], [], [], []
    l_nom = q[oq + 15]
    for i in range(n_seg):
        sv = nodes_r[i + 1] - nodes_r[i]
        ell = ca.sqrt(ca.dot(sv, sv))
        tau = sv / ell
        taus.append(tau)
        ells.append(ell)
        g_star.append(ca.dot(tau, nodes_v[i + 1] - nodes_v[i]))
    for i in range(n_seg):
        seg_l = l_r_new if i == 0 else l_nom
        l_dot = ld0_new if i == 0 else 0.0
        big_l.append(seg_l)
        # T+ = EA [eps_{n+1} + alpha eps_dot_{n+1}] = a + b g+, linear in the stretch rate g+ along tau:
        #   eps_{n+1} = (ell + h g+)/L+ - 1,  eps_dot_{n+1} = g+/L+ - (ell + h g+) L_dot/L+^2
        a_coef.append(ea * (ells[i] / seg_l - 1 - alpha * ells[i] * l_dot / seg_l**2))
        b_coef.append(ea * (h / seg_l + alpha * (1 / seg_l - h * l_dot / seg_l**2)))

    inv_m = [1.0 / m for m in masses]  # beads 0..k-1 = nodes 1..k
    w_end = ca.dot(taus[-1], w_c(taus[-1]))  # C's compliance along the last segment

    def solve(active):
        # row i: T_i (1 + h b_i (1/m_out + 1/m_in)) - h b_i c_{i,i+1}/m_out T_{i+1} - h b_i c_{i-1,i}/m_in T_{i-1}
        diag, lower, upper, rhs = [], [], [], []
        for i in range(n_seg):
            inv_out = w_end if i == k else inv_m[i]
            inv_in = inv_m[i - 1] if i >= 1 else 0.0
            hb = h * b_coef[i]
            dg = 1 + hb * (inv_out + inv_in)
            up = -hb * ca.dot(taus[i], taus[i + 1]) * inv_m[i] if i < k else 0.0
            lo = -hb * ca.dot(taus[i - 1], taus[i]) * inv_m[i - 1] if i >= 1 else 0.0
            rh = a_coef[i] + b_coef[i] * g_star[i]
            act = active[i]
            diag.append(act * dg + (1 - act))
            upper.append(act * up)
            lower.append(act * lo)
            rhs.append(act * rh)
        # Thomas algorithm
        cp, dp = [None] * n_seg, [None] * n_seg
        cp[0] = upper[0] / diag[0]
        dp[0] = rhs[0] / diag[0]
        for i in range(1, n_seg):
            den = diag[i] - lower[i] * cp[i - 1]
            cp[i] = upper[i] / den
            dp[i] = (rhs[i] - lower[i] * dp[i - 1]) / den
        t = [None] * n_seg
        t[-1] = dp[-1]
        for i in range(n_seg - 2, -1, -1):
            t[i] = dp[i] - cp[i] * t[i + 1]
        return t

    # pass 1: segments whose end-of-step strain is positive in free flight or that are taut now
    act1 = [ca.logic_or(ells[i] > big_l[i], ells[i] + h * g_star[i] > big_l[i]) for i in range(n_seg)]
    t1 = solve(act1)
    # pass 2: drop the segments that would have to push
    act2 = [ca.logic_and(act1[i], t1[i] > 0) for i in range(n_seg)]
    t2 = solve(act2)
    tens = [ca.fmax(0.0, act2[i] * t2[i]) for i in range(n_seg)]

    # velocities and positions (symplectic Euler)
    out = []
    vb_new = []
    for j in range(k):
        f = tens[j + 1] * taus[j + 1] - tens[j] * taus[j]
        vb_new.append(vb_star[j] + h * inv_m[j] * f)
    f_t = -tens[k] * taus[k]
    v_g_new = v_g_star + h * f_t / m_tot
    ph_dot_new = ph_dot_star - h * (lam / i_g) * ca.dot(bp, f_t)
    r_g_new = r_g + h * v_g_new
    ph_new = ph + h * ph_dot_new
    r_c_new = r_g_new - lam * ca.vertcat(ca.cos(ph_new), -ca.sin(ph_new))
    v_c_new = v_g_new - lam * ph_dot_new * ca.vertcat(-ca.sin(ph_new), -ca.cos(ph_new))
    for j in range(k):
        out.append(rb[j] + h * vb_new[j])
    out += vb_new
    out += [r_c_new, v_c_new, ph_new, ph_dot_new, l_r_new, ld0_new, m_reel_new]
    return ca.vertcat(*out), ca.vertcat(*tens)


def state_size(k: int) -> int:
    return 4 * k + 9


def param_size(k: int) -> int:
    return max(k - 1, 0) + 1 + 4 + 10 + 1


@functools.lru_cache(maxsize=None)
def substep_function(k: int) -> ca.Function:
    s, q = ca.SX.sym("s", state_size(k)), ca.SX.sym("q", param_size(k))
    s_new, t = _substep_exprs(k, s, q)
    return ca.Function(f"beads_substep_{k}", [s, q], [s_new, t])


@functools.lru_cache(maxsize=None)
def period_function(k: int, substeps: int) -> ca.Function:
    """Packed z = [s, q] -> [s after `substeps` steps, tensions of the last step, min and max tension per
    segment over the substeps]."""
    ns, nq = state_size(k), param_size(k)
    z = ca.SX.sym("z", ns + nq)
    s, q = z[:ns], z[ns:]
    f = substep_function(k)
    t_min = t_max = None
    for _ in range(substeps):
        s, t = f(s, q)
        t_min = t if t_min is None else ca.fmin(t_min, t)
        t_max = t if t_max is None else ca.fmax(t_max, t)
    return ca.Function(f"beads_period_{k}_{substeps}", [z], [ca.vertcat(s, t, t_min, t_max)])


# ------------------------------------------------------------------------------------------------
def _cross2(a, b) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


class BeadsTether:
    """State and stepping of the lumped-mass tether plant (numpy side).

    x6 (the controller's state of the true geometry) <-> robot C, v_C, phi, phi_dot; l0 = paid-out
    unstrained length.
    """

    def __init__(self, tether: TetherConfig, params: Params, dt: float, x0, l0: float | None = None,
                 l0_dot: float | None = None):
        self.cfg, self.p, self.dt = tether, params, float(dt)
        self.h = self.dt / tether.substeps
        self.l_nom = tether.nominal_segment_m
        x0 = np.asarray(x0, dtype=float)
        l, l_dot, th, th_dot, ph, ph_dot = x0
        l0 = float(l if l0 is None else l0)
        l0_dot = float(l_dot if l0_dot is None else l0_dot)
        if not l0 > 0:
            raise ModelError(f"initial paid-out length {l0} m must be > 0")
        if l0_dot < 0:
            raise ModelError(f"initial deploy rate {l0_dot} m/s must be >= 0 (a passive deployer cannot reel in)")
        e = np.array([math.cos(th), -math.sin(th)])
        e_th = np.array([-math.sin(th), -math.cos(th)])
        mu = params.mu
        k = min(max(0, int(math.floor(l0 / self.l_nom + 1e-9)) - 1), tether.capacity)
        l_r = l0 - k * self.l_nom
        # bead j (P outward) at unstrained distance s_j from P on the straight line PC (strain 0)
        s_arc = np.array([l_r + j * self.l_nom for j in range(k)])
        scale = l / l0  # place on the chord even if l != l0 (then uniformly strained)
        self.rb = np.array([sa * scale * e for sa in s_arc]).reshape(k, 2)
        self.vb = np.array([l_dot * e + sa * scale * th_dot * e_th for sa in s_arc]).reshape(k, 2)
        self.mb = np.full(k, mu * self.l_nom)
        if k >= 1:
            self.mb[0] = BETA * mu * l_r + mu * self.l_nom / 2
            self.m_c = mu * self.l_nom / 2
        else:
            self.m_c = BETA * mu * l_r
        self.r_c = l * e
        self.v_c = l_dot * e + l * th_dot * e_th
        self.phi, self.phi_dot = float(ph), float(ph_dot)
        self.l_r, self.l0_dot = l_r, l0_dot
        self.tension = np.zeros(k + 1)
        self.tension_min = np.zeros(k + 1)
        self.splits = 0
        self._fn: Buffered | None = None
        self._k_fn = -1
        self._phys = np.array([tether.EA_N, tether.alpha_s, params.omega, params.m_B, params.I_B, params.d,
                               params.d_M, mu, BETA, self.h])
        self._update_tension_from_state()

    # --- bookkeeping ---------------------------------------------------------------------------
    @property
    def k(self) -> int:
        return len(self.mb)

    @property
    def paid_out_length(self) -> float:
        return self.l_r + self.k * self.l_nom

    @property
    def reservoir_mass(self) -> float:
        return (1 - BETA) * self.p.mu * self.l_r

    @property
    def total_mass(self) -> float:
        """Tether mass in the model: beads + the robot's share at C + reservoir at P [kg]."""
        return float(self.mb.sum()) + self.m_c + self.reservoir_mass

    def _pack(self) -> np.ndarray:
        k = self.k
        m_reel = self.mb[0] if k >= 1 else self.m_c
        s = np.concatenate([self.rb.ravel(), self.vb.ravel(), self.r_c, self.v_c,
                            [self.phi, self.phi_dot, self.l_r, self.l0_dot, m_reel]])
        q = np.concatenate([self.mb[1:], [self.m_c if k >= 1 else 0.0], np.zeros(4), self._phys, [self.l_nom]])
        return np.concatenate([s, q])

    def _unpack(self, out: np.ndarray) -> None:
        k = self.k
        ns = state_size(k)
        s = out[:ns]
        self.rb = s[:2 * k].reshape(k, 2).copy()
        self.vb = s[2 * k:4 * k].reshape(k, 2).copy()
        o = 4 * k
        self.r_c, self.v_c = s[o:o + 2].copy(), s[o + 2:o + 4].copy()
        self.phi, self.phi_dot, self.l_r, self.l0_dot = (float(v) for v in s[o + 4:o + 8])
        if k >= 1:
            self.mb[0] = s[o + 8]
        else:
            self.m_c = float(s[o + 8])
        self.tension = out[ns:ns + k + 1].copy()
        self.tension_min = out[ns + k + 1:ns + 2 * (k + 1)].copy()
        self.tension_max = out[ns + 2 * (k + 1):ns + 3 * (k + 1)].copy()

    def _function(self) -> Buffered:
        k = self.k
        if self._k_fn != k:
            fn = period_function(k, self.cfg.substeps)
            self._fn = Buffered(fn, state_size(k) + param_size(k), state_size(k) + 3 * (k + 1))
            self._k_fn = k
        return self._fn

    # --- stepping ------------------------------------------------------------------------------
    def step(self, u) -> None:
        """One control period under the (already saturated) input u."""
        fn = self._function()
        z = self._pack()
        k = self.k
        z[state_size(k) + max(k - 1, 0) + 1:state_size(k) + max(k - 1, 0) + 5] = u
        fn.inputs[:] = z
        out = fn()
        if not np.all(np.isfinite(out)):
            raise FloatingPointError("beads integration produced a non-finite state")
        self._unpack(out)
        while self.l_r >= 2 * self.l_nom and self.k < self.cfg.capacity:
            self._split()

    def _split(self) -> None:
        """Split a new reel bead off the reel segment (mass exact, angular momentum about P exact)."""
        mu, l_nom, l_r = self.p.mu, self.l_nom, self.l_r
        k = self.k
        if k >= 1:
            r_r, v_r, m_r = self.rb[0].copy(), self.vb[0].copy(), float(self.mb[0])
            m_o = mu * l_nom
        else:
            r_r, v_r, m_r = self.r_c.copy(), self.v_c.copy(), float(self.m_c)
            m_o = mu * l_nom / 2
        f = (l_r - l_nom) / l_r
        m_n = BETA * mu * (l_r - l_nom) + mu * l_nom / 2
        dm = m_r - m_o
        rr = float(np.hypot(*r_r))
        e = r_r / rr
        t = np.array([-e[1], e[0]])  # e x t = +1
        v_rad = f * float(v_r @ e) + (1 - f) * self.l0_dot * rr / l_r
        # angular momentum: m_n (f r_r) x v_n = dm r_r x v_r  ->  v_n.t = dm (v_r.t) / (m_n f)
        v_tan = dm * float(v_r @ t) / (m_n * f)
        r_n, v_n = f * r_r, v_rad * e + v_tan * t
        if k >= 1:
            self.mb[0] = m_o
        else:
            self.m_c = m_o
        self.rb = np.vstack([r_n[None, :], self.rb])
        self.vb = np.vstack([v_n[None, :], self.vb])
        self.mb = np.concatenate([[m_n], self.mb])
        self.l_r = l_r - l_nom
        self.splits += 1
        self.tension = np.concatenate([[self.tension[0]], self.tension])
        self.tension_min = np.concatenate([[self.tension_min[0]], self.tension_min])
        self.tension_max = np.concatenate([[self.tension_max[0]], self.tension_max])

    def _update_tension_from_state(self) -> None:
        self.tension = self.constitutive_tension()
        self.tension_min = self.tension.copy()
        self.tension_max = self.tension.copy()  # max per segment over the last period's substeps

    # --- reports -------------------------------------------------------------------------------
    def points(self) -> np.ndarray:
        """(k + 2, 2): P, beads (P outward), C in the orbital frame [m]."""
        return np.vstack([np.zeros((1, 2)), self.rb, self.r_c[None, :]])

    def velocities(self) -> np.ndarray:
        return np.vstack([np.zeros((1, 2)), self.vb, self.v_c[None, :]])

    def segment_lengths(self) -> tuple[np.ndarray, np.ndarray]:
        """(chord length, unstrained length) of every segment."""
        pts = self.points()
        ell = np.hypot(*np.diff(pts, axis=0).T)
        big_l = np.full(self.k + 1, self.l_nom)
        big_l[0] = self.l_r
        return ell, big_l

    def constitutive_tension(self) -> np.ndarray:
        """String law T = EA max(0, eps + alpha eps_dot) (eps > 0), from the current state."""
        pts, vel = self.points(), self.velocities()
        dr, dv = np.diff(pts, axis=0), np.diff(vel, axis=0)
        ell, big_l = self.segment_lengths()
        l_dot = np.zeros(self.k + 1)
        l_dot[0] = self.l0_dot
        eps = ell / big_l - 1
        eps_dot = np.einsum("ij,ij->i", dr, dv) / ell / big_l - ell * l_dot / big_l**2
        t = self.cfg.EA_N * np.maximum(0.0, eps + self.cfg.alpha_s * eps_dot)
        return np.where(eps > 0, t, 0.0)

    def x6(self) -> np.ndarray:
        """[l = |PC|, l_dot, theta, theta_dot, phi, phi_dot] of the true geometry."""
        xc, zc = self.r_c
        l = math.hypot(xc, zc)
        e = self.r_c / l
        e_th = np.array([e[1], -e[0]])  # (-sin th, -cos th) with e = (cos th, -sin th)
        return np.array([l, float(self.v_c @ e), math.atan2(-zc, xc), float(self.v_c @ e_th) / l,
                         self.phi, self.phi_dot])

    def max_bow(self) -> float:
        if self.k == 0:
            return 0.0
        l = float(np.hypot(*self.r_c))
        return float(np.max(np.abs(self.rb[:, 0] * self.r_c[1] - self.rb[:, 1] * self.r_c[0])) / l)

    def robot_point_B(self) -> np.ndarray:
        return self.r_c + self.p.d * np.array([math.cos(self.phi), -math.sin(self.phi)])

    def robot_velocity_B(self) -> np.ndarray:
        return self.v_c + self.p.d * self.phi_dot * np.array([-math.sin(self.phi), -math.cos(self.phi)])

    def jacobi_integral(self) -> float:
        """T2 - U_tidal + elastic energy of chain + robot (conserved: fixed length, alpha = 0, u = 0)."""
        w = self.p.omega
        ke = 0.5 * float(np.sum(self.mb * np.sum(self.vb**2, axis=1)))
        tidal = 1.5 * w**2 * float(np.sum(self.mb * self.rb[:, 1] ** 2))
        v_b, r_b = self.robot_velocity_B(), self.robot_point_B()
        ke += 0.5 * self.m_c * float(self.v_c @ self.v_c) + 0.5 * self.p.m_B * float(v_b @ v_b) \
            + 0.5 * self.p.I_B * self.phi_dot**2
        tidal += 1.5 * w**2 * (self.m_c * self.r_c[1] ** 2 + self.p.m_B * r_b[1] ** 2)
        ell, big_l = self.segment_lengths()
        eps = np.maximum(ell / big_l - 1, 0.0)
        elastic = float(np.sum(0.5 * self.cfg.EA_N * big_l * eps**2))
        return ke - tidal + elastic

    def angular_momentum(self) -> float:
        """About P, relative to the orbital frame, of beads + robot (the reservoir at P has none).
        Sign as model.angular_momentum (positive with theta_dot > 0)."""
        # with e = (cos th, -sin th), theta_dot > 0 is  r x v < 0 in (x, z); use -cross
        h = -float(np.sum(self.mb * (self.rb[:, 0] * self.vb[:, 1] - self.rb[:, 1] * self.vb[:, 0])))
        r_b, v_b = self.robot_point_B(), self.robot_velocity_B()
        h -= self.m_c * _cross2(self.r_c, self.v_c) + self.p.m_B * _cross2(r_b, v_b)
        return h + self.p.I_B * self.phi_dot

    def state_report(self) -> dict:
        ell, big_l = self.segment_lengths()
        slack = bool(np.any(ell <= big_l) or np.any(self.tension <= 0))
        return {
            "tension_C_N": float(self.tension[-1]),
            "tension_P_N": float(self.tension[0]),
            "min_tension_N": float(self.tension_min.min()),
            "max_tension_N": float(self.tension.max()),
            "paid_out_length_m": float(self.paid_out_length),
            "paid_out_rate_mps": float(self.l0_dot),
            "chord_length_m": float(np.hypot(*self.r_c)),
            "max_bow_m": self.max_bow(),
            "slack": slack,
            "slack_segments": int(np.sum(self.tension <= 0)),
            "max_strain": float(np.max(ell / big_l - 1)),
            "n_beads_active": self.k,
            "tether_mass_kg": self.total_mass,
        }
