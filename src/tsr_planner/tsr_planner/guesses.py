"""Initial points of the NLP: the kinematic cold-start guess and the transfer of a previous solution (primal and
dual) onto a new mesh (refinement step or replan)."""
from __future__ import annotations

import numpy as np

from . import lgr
from .mesh import Mesh
from .problem import N_U, N_X, PlannerConfig
from .solution import CollocationSolution
from .transcription import Transcription


def initial_guess(cfg: PlannerConfig, x0: np.ndarray, xf: np.ndarray, tf: float,
                  times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Kinematic guess at `times`: l a cubic meeting l, l_dot at both ends (its acceleration, clipped to the
    deploy bounds, is the l_ddot0 guess), theta a smoothstep from theta0 to thetaf (rate zero at both ends),
    phi linear between its end values, thrusts zero."""
    s = np.clip(np.asarray(times, dtype=float) / tf, 0.0, 1.0)
    l0, v0, lf, vf = x0[0], x0[1], xf[0], xf[1]
    c2 = 3 * (lf - l0) - (2 * v0 + vf) * tf
    c3 = -2 * (lf - l0) + (v0 + vf) * tf
    l = l0 + v0 * tf * s + c2 * s**2 + c3 * s**3
    l_dot = v0 + (2 * c2 * s + 3 * c3 * s**2) / tf
    l_ddot = (2 * c2 + 6 * c3 * s) / tf**2
    smooth, dsmooth = 3 * s**2 - 2 * s**3, (6 * s - 6 * s**2) / tf
    th = x0[2] + (xf[2] - x0[2]) * smooth
    th_dot = (xf[2] - x0[2]) * dsmooth + x0[3] * (1 - s) ** 2
    ph = x0[4] + (xf[4] - x0[4]) * s
    ph_dot = np.full_like(s, (xf[4] - x0[4]) / tf)
    X = np.column_stack([np.maximum(l, cfg.min_tether_length_m), l_dot, th, th_dot,
                         np.clip(ph, cfg.phi_min, cfg.phi_max), ph_dot])
    U = np.zeros((s.size, N_U))
    U[:, 0] = np.clip(l_ddot, cfg.deploy_accel_min, cfg.deploy_accel_max)
    return X, U


def _node_quadrature(mesh: Mesh, tf: float) -> tuple[np.ndarray, np.ndarray]:
    """Per collocation point: LGR weight w_i and c_i w_i with c_i = h_k / 2 (the quadrature factor)."""
    w = np.concatenate([lgr.weights(n) for n in mesh.degrees])
    c = np.concatenate([np.full(n, 0.5 * tf * f) for f, n in zip(mesh.fractions, mesh.degrees)])
    return w, c * w


def transfer_guess(prev: CollocationSolution, prev_warm: dict | None, tr: Transcription, tf_new: float, shift: float,
                   cfg: PlannerConfig, x0, xf, blend: float = 0.0):
    """Initial point on a new mesh from a previous solution evaluated at t + shift (old clock): primal from its
    polynomials; duals (if available) as densities interpolated in time, so that the defect multipliers
    Lambda_i = w_i lambda(t_i) (LGR costate relation) and bound multipliers nu_i = c_i w_i mu(t_i) carry over
    (exactly on intervals the two meshes share)."""
    mesh = tr.mesh
    t_new = mesh.node_fractions() * tf_new + shift
    Xg, Ug = prev.evaluate(t_new)
    Ug = np.clip(Ug[:-1], cfg.input_lower, cfg.input_upper)
    if blend > 0:
        # fade the jump between the new initial state and the old trajectory out over `blend` s
        w = np.clip(1.0 - (t_new - t_new[0]) / blend, 0.0, 1.0)[:, None]
        Xg = Xg + w * (np.asarray(x0) - Xg[0])
    Xg[0], Xg[-1] = x0, xf
    z0 = tr.pack(Xg, Ug, tf_new)
    if prev_warm is None:
        return z0, None, None
    nco = prev.mesh.n_collocation
    t_old = prev.node_times[:-1]
    w_old, cw_old = _node_quadrature(prev.mesh, prev.tf)
    w_new, cw_new = _node_quadrature(mesh, tf_new)
    lam_g_prev = prev_warm["lam_g"]
    lam_g = lam_g_prev[:N_X * nco].reshape(nco, N_X) / w_old[:, None]
    lam_w = prev_warm["lam_x"][:10 * nco].reshape(nco, 10) / cw_old[:, None]
    tc = t_new[:-1]
    lam_g_new = np.column_stack([np.interp(tc, t_old, lam_g[:, j]) for j in range(N_X)]) * w_new[:, None]
    lam_w_new = np.column_stack([np.interp(tc, t_old, lam_w[:, j]) for j in range(10)]) * cw_new[:, None]
    lam_x = np.concatenate([lam_w_new.reshape(-1), prev_warm["lam_x"][10 * nco:10 * nco + N_X]]
                           + ([prev_warm["lam_x"][-1:]] if tr.free_tf and prev.mesh is not None else []))
    if lam_x.size != tr.n_vars:  # tf mode changed: no dual start
        return z0, None, None
    lam_g_out = [lam_g_new.reshape(-1)]
    if tr.tension:
        # tension multipliers are pointwise path-constraint multipliers, nu_i = c_i w_i mu(t_i) like the bound
        # multipliers; a previous solve without the constraint starts them at 0
        if lam_g_prev.size == N_X * nco + nco:
            dens = lam_g_prev[N_X * nco:] / cw_old
            lam_g_out.append(np.interp(tc, t_old, dens) * cw_new)
        else:
            lam_g_out.append(np.zeros(tr.nc))
    return z0, lam_x, np.concatenate(lam_g_out)

