"""The collocation solution of one mesh: states and controls with their polynomials, resampling, tensions."""
from __future__ import annotations

import casadi as ca
import numpy as np

from tsr_plant import model as tsr_model

from . import lgr
from . import models as planner_models
from .mesh import Mesh, interval_errors
from .problem import N_U, N_X, PlannerConfig
from .transcription import INPUT_SCALE


class CollocationSolution:
    """States and controls on an LGR mesh, with their collocation (Lagrange) polynomials.

    X (n_collocation + 1, 6) at the state nodes, U (n_collocation, 4) at the collocation points."""

    def __init__(self, mesh: Mesh, tf: float, X: np.ndarray, U: np.ndarray):
        self.mesh, self.tf = mesh, float(tf)
        self.X = np.asarray(X, dtype=float).reshape(mesh.n_collocation + 1, N_X)
        self.U = np.asarray(U, dtype=float).reshape(mesh.n_collocation, N_U)

    @property
    def node_times(self) -> np.ndarray:
        return self.mesh.node_fractions() * self.tf

    @property
    def interval_times(self) -> np.ndarray:
        return self.mesh.boundaries * self.tf

    def interval_of(self, t: np.ndarray) -> np.ndarray:
        b = self.interval_times
        return np.clip(np.searchsorted(b, t, side="right") - 1, 0, self.mesh.n_intervals - 1)

    def evaluate(self, t) -> tuple[np.ndarray, np.ndarray]:
        """x (len(t), 6) and u (len(t), 4) from the interval polynomials (held outside [0, tf])."""
        t = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.tf)
        k_of = self.interval_of(t)
        xs, us = np.empty((t.size, N_X)), np.empty((t.size, N_U))
        b, off = self.interval_times, self.mesh.offsets
        for k in np.unique(k_of):
            sel = k_of == k
            n = self.mesh.degrees[k]
            tau = 2.0 * (t[sel] - b[k]) / (b[k + 1] - b[k]) - 1.0
            xs[sel] = lgr.lagrange_matrix(lgr.support(n), tau) @ self.X[off[k]:off[k] + n + 1]
            us[sel] = lgr.lagrange_matrix(lgr.points(n), tau) @ self.U[off[k]:off[k] + n]
        return xs, us

    def final_control(self) -> np.ndarray:
        """Control at tf, which is not a collocation point: the last collocation value, held (extrapolating
        the control polynomial to tf is unreliable)."""
        return self.U[-1].copy()

    def interval_errors(self, f: ca.Function, p: np.ndarray, scale: np.ndarray, extra: int = 1) -> np.ndarray:
        """Max relative state error per interval (GPOPS-II estimate, mesh.interval_errors)."""
        return interval_errors(self, f, p, scale, extra)


def node_tensions(sol: CollocationSolution, cfg: PlannerConfig) -> np.ndarray:
    """Tether tension at C [N] at the collocation points (where the optional constraint is imposed)."""
    t = tsr_model.tether_force(cfg.model)(sol.X[:-1].T, sol.U.T, cfg.params.vector())
    return np.asarray(t)[0]


def _trajectory(t, X, U, cfg: PlannerConfig, info: dict, start_time: float = 0.0):
    """tsr_msgs_py.views.Trajectory at times t, xdot from the model."""
    from tsr_msgs_py.views import Trajectory

    f = planner_models.dynamics(cfg.model)
    xd = np.asarray(f(X.T, U.T, cfg.params.vector())).T
    return Trajectory(t, X, U, xd, info, start_time)


def dense_trajectory(sol: CollocationSolution, cfg: PlannerConfig, dt: float = 1.0, info=None,
                     start_time: float = 0.0):
    """The solution resampled every dt s plus all nodes and interval boundaries (see PlanResult.dense)."""
    if not dt > 0:
        raise ValueError(f"dt={dt} must be > 0")
    grid = np.concatenate([np.arange(0.0, sol.tf, dt), sol.interval_times, sol.node_times, [sol.tf]])
    grid = np.unique(np.round(grid, 9))
    keep = np.concatenate([[True], np.diff(grid) > 1e-6])
    grid = grid[keep]
    X, U = sol.evaluate(grid)
    lo, hi = cfg.input_lower, cfg.input_upper
    overshoot = float(np.max(np.maximum(U - hi, lo - U).clip(min=0) / INPUT_SCALE))
    U = np.clip(U, lo, hi)
    meta = dict(info or {})
    meta.update({"resampled_dt_s": float(dt), "control_overshoot_clipped_scaled": overshoot})
    return _trajectory(grid, X, U, cfg, meta, start_time)

