"""Linear Kalman filter of the robot as a point mass in the CW/Hill frame with the line force as a disturbance.

State s = [x_B, z_B, vx_B, vz_B, f_x, f_z]: the robot's centre of mass B (orbital frame, [m, m/s]) and the
external force on the robot that the commanded thrust does not explain [N] (the line force at C; also
whatever actuator errors add), a random walk.  Continuous model (m = robot mass):
    r' = v,   v' = c(r, v) + (R_F(phi) F_body + f) / m,   f' = w_f,
    c = (2 w vz, -2 w vx + 3 w^2 z)   (CW terms as in tsr_plant.model.tether_force / beads._cw)
discretized exactly for a thrust held over a control period (matrix exponential, Van Loan for the
process noise).  Why B and not C: the translational equation of a rigid body is exact at its centre of
mass whatever point the forces act at, so neither the attitude loop (phi_ddot) nor the C-B lever enters
the dynamics.  They enter only the conversion C <-> B, done with the measured attitude:
    r_B = r_C + d b(phi),   v_B = v_C + d phi_dot b'(phi),   b = (cos phi, -sin phi), b' = db/dphi.
(Modelling C itself as the point mass would omit m d (phi_ddot b' - phi_dot^2 b): 0.09-0.24 N at the
attitude thruster's full torque, more than the line force; docs/estimation.md.)

Latency: each reading is stamped with its sample time; the filter runs at the newest navigation sample's
time and the output is predicted to the current time through the thrust commands issued since (kept
here); phi, phi_dot are propagated with the commanded F_M and the estimated line force's moment about
B (see LineForceEstimator).  With perfect readings (zero noise, zero latency, zero R) the output is the
truth to round-off.  Optional pseudo-measurement of the line force from the reel:
f ~ -T_P r_C / |r_C| (taut string along the chord), with its own (large) standard deviation.
Own numpy KF (not filterpy): 6 states, one fixed transition; avoids a dependency and keeps the latency
replay explicit.  Deterministic: no random draws.
"""
from __future__ import annotations

import collections
import dataclasses
import math

import numpy as np
from scipy.linalg import expm

from tsr_plant.model import ModelError, Params, body_to_orbital
from tsr_plant.navigation import DeployerReading, NavReading

from .approach_inputs import ApproachInputs

N_STATE = 6


@dataclasses.dataclass(frozen=True)
class EstimatorConfig:
    """Model and noise figures of the filter; SI units. Defaults: the chapter's robot and the typical sensor
    of tsr_plant.navigation (TYPICAL_NAV_NOISE_STD)."""

    period_s: float = 0.1  # control period: thrust held over it [s]
    mass_kg: float = Params.m_B  # robot mass m [kg]
    cb_offset_m: float = Params.d  # d = |CB| [m]
    inertia_kgm2: float = Params.I_B  # robot inertia about B [kg m^2] (attitude prediction over the latency)
    attitude_arm_m: float = Params.d_M  # arm of the attitude thrust F_M [m]
    omega_radps: float = Params.omega  # orbit rate [rad/s]
    position_std_m: float = 0.03  # nav noise of r_C, per axis (1 sigma) [m]
    velocity_std_mps: float = 0.003  # of v_C [m/s]
    phi_std_rad: float = 5e-4  # of phi [rad]
    phi_dot_std_radps: float = 1e-4  # of phi_dot [rad/s]
    accel_psd: float = 1e-8  # white acceleration noise (unmodelled) [m^2/s^3]
    force_psd: float = 1e-4  # line-force random walk [N^2/s]: 0.01 N change per 1 s is 1 sigma
    tension_pseudo_std_N: float = 0.0  # > 0: use -T_P * chord direction as a measurement of f, this 1 sigma
    initial_position_std_m: float = 1.0  # prior about the first reading [m]
    initial_velocity_std_mps: float = 0.1  # [m/s]
    initial_force_std_N: float = 0.2  # prior about f = 0 [N] (0.2 N: the thrust limit)
    max_latency_periods: int = 50  # oldest reading accepted [control periods]

    def __post_init__(self):
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ModelError(f"estimator {f.name}={v!r} must be a finite number")
        positive = ("period_s", "mass_kg", "inertia_kgm2", "force_psd", "initial_position_std_m",
                    "initial_velocity_std_mps", "initial_force_std_N")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ModelError(f"estimator {name}={getattr(self, name)} must be > 0")
        for name in ("cb_offset_m", "attitude_arm_m", "omega_radps", "position_std_m", "velocity_std_mps",
                     "phi_std_rad", "phi_dot_std_radps", "accel_psd", "tension_pseudo_std_N"):
            if getattr(self, name) < 0:
                raise ModelError(f"estimator {name}={getattr(self, name)} must be >= 0")
        if int(self.max_latency_periods) != self.max_latency_periods or not 0 <= self.max_latency_periods <= 1000:
            raise ModelError(f"estimator max_latency_periods={self.max_latency_periods} must be an integer in "
                             "[0, 1000]")
        object.__setattr__(self, "max_latency_periods", int(self.max_latency_periods))


def discrete_model(cfg: EstimatorConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Phi, Gamma, Q) over one period: s+ = Phi s + Gamma F_orbital + w, cov(w) = Q."""
    w, m, dt = cfg.omega_radps, cfg.mass_kg, cfg.period_s
    a = np.zeros((N_STATE, N_STATE))
    a[0, 2] = a[1, 3] = 1.0
    a[2, 3], a[3, 2], a[3, 1] = 2 * w, -2 * w, 3 * w**2
    a[2, 4] = a[3, 5] = 1.0 / m
    b = np.zeros((N_STATE, 2))
    b[2, 0] = b[3, 1] = 1.0 / m
    qc = np.diag([0.0, 0.0, cfg.accel_psd, cfg.accel_psd, cfg.force_psd, cfg.force_psd])
    # input: expm([[A, B], [0, 0]] dt) = [[Phi, Gamma], [0, I]]
    aug = np.zeros((N_STATE + 2, N_STATE + 2))
    aug[:N_STATE, :N_STATE], aug[:N_STATE, N_STATE:] = a, b
    e = expm(aug * dt)
    phi, gamma = e[:N_STATE, :N_STATE], e[:N_STATE, N_STATE:]
    # Van Loan: expm([[-A, Qc], [0, A^T]] dt) = [[., Phi^-1 Q], [0, Phi^T]]
    vl = np.zeros((2 * N_STATE, 2 * N_STATE))
    vl[:N_STATE, :N_STATE], vl[:N_STATE, N_STATE:], vl[N_STATE:, N_STATE:] = -a, qc, a.T
    ev = expm(vl * dt)
    q = ev[N_STATE:, N_STATE:].T @ ev[:N_STATE, N_STATE:]
    return phi, gamma, 0.5 * (q + q.T)


def _b(phi: float) -> tuple[np.ndarray, np.ndarray]:
    """x_B axis b(phi) and its derivative b'(phi) in the orbital frame."""
    c, s = math.cos(phi), math.sin(phi)
    return np.array([c, -s]), np.array([-s, -c])


class LineForceEstimator:
    """Call `step` once per control period, in time order.

    step(t_s, nav, deployer, thrust_N): nav and deployer are the readings delivered at t_s (stamped with
    their sample times, <= t_s, on the control grid); thrust_N = [F_Bx, F_Bz, F_M] [N] is the thrust
    command applied over the previous period [t_s - period_s, t_s) (ignored on the first call).
    Returns the ApproachInputs at t_s.

    Attitude over the latency: phi and phi_dot of the newest reading are propagated to t_s with
    I_B phi_ddot = F_M d_M - d b'(phi) . f  (about B: the thrust at B has no moment, the line force at C
    has; f the estimated line force, held), i.e. the attitude equation of the beads plant's rigid robot."""

    def __init__(self, config: EstimatorConfig | None = None):
        self.config = cfg = config or EstimatorConfig()
        self._transition, self._gamma, self._q = discrete_model(cfg)
        self._h_nav = np.hstack([np.eye(4), np.zeros((4, 2))])
        self._h_force = np.hstack([np.zeros((2, 4)), np.eye(2)])
        self._eye = np.eye(N_STATE)
        self._s: np.ndarray | None = None  # filter state at period index self._k_filter
        self._p: np.ndarray | None = None
        self._k_filter = -1
        self._k_last = -1  # period index of the last step
        # thrust in the orbital frame applied over [k, k+1), by k; deployer readings by sample index
        self._thrust: collections.OrderedDict[int, np.ndarray] = collections.OrderedDict()
        self._torque_thrust: dict[int, float] = {}  # F_M applied over [k, k+1) [N]
        self._deployer: collections.OrderedDict[int, DeployerReading] = collections.OrderedDict()
        self._phi_est = (0.0, 0.0)  # (phi, phi_dot) estimated at the last step
        self.nav_updates = 0  # navigation readings used (a repeated sample is used once)

    # --- time grid -----------------------------------------------------------------------------
    def _index(self, t: float, what: str) -> int:
        k = round(t / self.config.period_s)
        if not math.isfinite(t) or t < 0 or abs(t / self.config.period_s - k) > 1e-6:
            raise ModelError(f"estimator: {what} time {t} s is not on the control grid (period "
                             f"{self.config.period_s} s)")
        return int(k)

    # --- the filter ----------------------------------------------------------------------------
    def _predict(self, s, p, k):
        f = self._thrust.get(k)
        s = self._transition @ s + (self._gamma @ f if f is not None else 0.0)
        return s, self._transition @ p @ self._transition.T + self._q

    def _update(self, s, p, z, h, r):
        y = z - h @ s
        ph = p @ h.T
        sm = h @ ph + r
        k_gain = np.linalg.solve(sm, ph.T).T
        s = s + k_gain @ y
        i_kh = self._eye - k_gain @ h
        p = i_kh @ p @ i_kh.T + k_gain @ r @ k_gain.T  # Joseph form
        return s, 0.5 * (p + p.T)

    def _nav_measurement(self, nav: NavReading) -> tuple[np.ndarray, np.ndarray]:
        """[r_B, v_B] from a reading of C, and its covariance (attitude errors through the lever d)."""
        cfg, d = self.config, self.config.cb_offset_m
        b, bp = _b(nav.phi)
        z = np.concatenate([nav.r_C + d * b, nav.v_C + d * nav.phi_dot * bp])
        bpp, bb = np.outer(bp, bp), np.outer(b, b)
        r = np.zeros((4, 4))
        r[0, 0] = r[1, 1] = cfg.position_std_m**2
        r[2, 2] = r[3, 3] = cfg.velocity_std_mps**2
        r[:2, :2] += (d * cfg.phi_std_rad) ** 2 * bpp
        r[2:, 2:] += (d * cfg.phi_dot_std_radps) ** 2 * bpp + (d * nav.phi_dot * cfg.phi_std_rad) ** 2 * bb
        return z, r

    def _initialize(self, nav: NavReading, k: int) -> None:
        cfg = self.config
        z, r = self._nav_measurement(nav)
        self._s = np.concatenate([z, np.zeros(2)])
        p = np.diag([cfg.initial_position_std_m**2] * 2 + [cfg.initial_velocity_std_mps**2] * 2
                    + [cfg.initial_force_std_N**2] * 2)
        self._p = p
        self._s, self._p = self._update(self._s, self._p, z, self._h_nav, r)
        self._k_filter = k
        self.nav_updates = 1

    def _force_pseudo_update(self, nav: NavReading, k: int) -> None:
        sd = self.config.tension_pseudo_std_N
        older = [j for j in self._deployer if j <= k]
        rng = float(np.hypot(*nav.r_C))
        if not sd > 0 or not older or rng <= 0:
            return
        dep = self._deployer[older[-1]]
        z = -max(dep.tension_P, 0.0) * nav.r_C / rng
        self._s, self._p = self._update(self._s, self._p, z, self._h_force, sd**2 * np.eye(2))

    def _attitude(self, nav: NavReading, k_nav: int, k_now: int, force: np.ndarray) -> tuple[float, float]:
        """phi, phi_dot at k_now from the reading at k_nav, through the F_M commands issued since."""
        cfg = self.config
        ph, ph_dot, dt = nav.phi, nav.phi_dot, cfg.period_s
        for k in range(k_nav, k_now):
            ph_dd = (self._torque_thrust.get(k, 0.0) * cfg.attitude_arm_m
                     - cfg.cb_offset_m * float(_b(ph)[1] @ force)) / cfg.inertia_kgm2
            ph, ph_dot = ph + dt * ph_dot + 0.5 * dt * dt * ph_dd, ph_dot + dt * ph_dd
        return ph, ph_dot

    def step(self, t_s: float, nav: NavReading, deployer: DeployerReading, thrust_N) -> ApproachInputs:
        cfg = self.config
        k_now = self._index(t_s, "step")
        k_nav, k_dep = self._index(nav.t_s, "nav reading"), self._index(deployer.t_s, "deployer reading")
        if self._k_last >= 0 and k_now != self._k_last + 1:
            raise ModelError(f"estimator: step at t={t_s} s does not follow the previous one "
                             f"(t={self._k_last * cfg.period_s} s); call once per period")
        for k, what in ((k_nav, "nav"), (k_dep, "deployer")):
            if not k_now - cfg.max_latency_periods <= k <= k_now:
                raise ModelError(f"estimator: {what} reading of t={k * cfg.period_s:g} s at t={t_s} s is in the "
                                 f"future or older than max_latency_periods={cfg.max_latency_periods}")
        if self._k_last >= 0:  # the thrust applied over [t_s - period, t_s), rotated by the mid-period attitude
            try:
                f_body = np.asarray(thrust_N, dtype=float).reshape(-1)
            except (TypeError, ValueError):
                f_body = np.array([np.nan])
            if f_body.shape != (3,) or not np.all(np.isfinite(f_body)):
                raise ModelError(f"estimator: thrust_N must be 3 finite values [F_Bx, F_Bz, F_M], got {thrust_N}")
            ph, ph_dot = self._phi_est
            self._thrust[self._k_last] = body_to_orbital(f_body[:2], ph + 0.5 * ph_dot * cfg.period_s)
            self._torque_thrust[self._k_last] = float(f_body[2])
        self._deployer[k_dep] = deployer
        if self._s is None:
            self._initialize(nav, k_nav)
            self._force_pseudo_update(nav, k_nav)
        elif k_nav > self._k_filter:  # a new navigation sample: catch the filter up to it, then update
            s, p = self._s, self._p
            for k in range(self._k_filter, k_nav):
                s, p = self._predict(s, p, k)
            z, r = self._nav_measurement(nav)
            self._s, self._p = self._update(s, p, z, self._h_nav, r)
            self._k_filter = k_nav
            self.nav_updates += 1
            self._force_pseudo_update(nav, k_nav)
        self._k_last = k_now
        self._forget(min(self._k_filter, k_dep))
        # predict from the filter time to now through the commands issued since
        s, p = self._s, self._p
        for k in range(self._k_filter, k_now):
            s, p = self._predict(s, p, k)
        phi, phi_dot = self._attitude(nav, k_nav, k_now, s[4:6])
        self._phi_est = (phi, phi_dot)
        b, bp = _b(phi)
        d = cfg.cb_offset_m
        dep_lag_s = (k_now - k_dep) * cfg.period_s
        return ApproachInputs(
            t_s=t_s, r_C=s[0:2] - d * b, v_C=s[2:4] - d * phi_dot * bp, phi=phi, phi_dot=phi_dot,
            l0=deployer.l0 + deployer.l0_dot * dep_lag_s, l0_dot=deployer.l0_dot, tension_P=deployer.tension_P,
            force_C=s[4:6].copy(), force_C_cov=p[4:6, 4:6].copy())

    def _forget(self, k_keep: int) -> None:
        for store in (self._thrust, self._deployer):
            while store and next(iter(store)) < k_keep - 1:
                store.popitem(last=False)
        for k in [k for k in self._torque_thrust if k < k_keep - 1]:
            del self._torque_thrust[k]

    def covariance(self) -> np.ndarray:
        """6x6 covariance of [r_B, v_B, f] at the filter time (the newest navigation sample)."""
        if self._p is None:
            raise ModelError("estimator: no reading yet")
        return self._p.copy()
