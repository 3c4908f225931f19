"""Mesh of the LGR transcription: intervals and degrees, the per-interval error estimate, hp refinement.

A mesh lives on normalized time s = t / tf in [0, 1]. Error estimate: `interval_errors` (GPOPS-II); hp
refinement: `refine_mesh` (Patterson, Hager & Rao 2015, as in GPOPS-II).
"""
from __future__ import annotations

import dataclasses
import functools
import math

import casadi as ca
import numpy as np

from . import lgr
from .errors import PlannerConfigError
from .transcription import STATE_SCALE


@dataclasses.dataclass(frozen=True)
class Mesh:
    """Mesh on normalized time s = t / tf in [0, 1]: interval lengths (fractions, summing to 1) and LGR degrees."""

    fractions: tuple
    degrees: tuple

    def __post_init__(self):
        fr = np.asarray(self.fractions, dtype=float).reshape(-1)
        deg = tuple(int(d) for d in self.degrees)
        if fr.size == 0 or fr.size != len(deg):
            raise PlannerConfigError(f"mesh: {fr.size} fractions but {len(deg)} degrees")
        if not np.all(np.isfinite(fr)) or np.any(fr <= 0):
            raise PlannerConfigError("mesh: interval fractions must be finite and > 0")
        if min(deg) < 1:
            raise PlannerConfigError(f"mesh: degrees must be >= 1, got {min(deg)}")
        fr = fr / fr.sum()
        object.__setattr__(self, "fractions", tuple(float(round(v, 12)) for v in fr))
        object.__setattr__(self, "degrees", deg)

    @classmethod
    def uniform(cls, intervals: int, degree: int) -> "Mesh":
        return cls(tuple([1.0 / intervals] * intervals), tuple([degree] * intervals))

    @property
    def n_intervals(self) -> int:
        return len(self.degrees)

    @property
    def n_collocation(self) -> int:
        return int(sum(self.degrees))

    @property
    def boundaries(self) -> np.ndarray:
        b = np.concatenate([[0.0], np.cumsum(self.fractions)])
        b[-1] = 1.0
        return b

    @property
    def offsets(self) -> np.ndarray:
        """Index of each interval's first node (state and control)."""
        return np.concatenate([[0], np.cumsum(self.degrees)[:-1]]).astype(int)

    def node_fractions(self) -> np.ndarray:
        """Normalized times of the n_collocation + 1 state nodes (collocation points and the final point)."""
        b = self.boundaries
        s = [b[k] + (lgr.points(n) + 1.0) / 2.0 * self.fractions[k] for k, n in enumerate(self.degrees)]
        return np.concatenate(s + [[1.0]])

    def cut(self, s_cut: float, min_fraction: float = 0.05) -> "Mesh":
        """The part of the mesh after normalized time s_cut, renormalized to [0, 1]. The interval containing s_cut
        is truncated, or merged into the next one when less than min_fraction of it remains."""
        b = self.boundaries
        k = int(np.clip(np.searchsorted(b, s_cut, side="right") - 1, 0, self.n_intervals - 1))
        fr = [b[k + 1] - s_cut] + list(self.fractions[k + 1:])
        deg = [self.degrees[k]] + list(self.degrees[k + 1:])
        if len(fr) > 1 and fr[0] < min_fraction * self.fractions[k]:
            fr[1] += fr[0]
            fr, deg = fr[1:], deg[1:]
        return Mesh(tuple(fr), tuple(deg))

    def summary(self) -> dict:
        return {"intervals": self.n_intervals, "nodes": self.n_collocation + 1,
                "degree_min": min(self.degrees), "degree_max": max(self.degrees)}


# ------------------------------------------------------------------------------ error estimate
def interval_errors(sol, f: ca.Function, p: np.ndarray, scale: np.ndarray, extra: int = 1) -> np.ndarray:
    """Max relative state error per interval of the CollocationSolution `sol` (GPOPS-II estimate).

    On each interval of degree N, take M = N + extra LGR points, evaluate the state and control
    polynomials there, integrate the dynamics with the degree-M LGR integration matrix from the interval
    start, and compare with the state polynomial at the M points after -1. Relative to
    scale_i = max(max_t |x_i|, STATE_SCALE_i)."""
    b, off = sol.interval_times, sol.mesh.offsets
    blocks = [(k, n, n + extra) for k, n in enumerate(sol.mesh.degrees)]
    # all dynamics evaluations in one mapped call
    xe, ue, x_end = [], [], []
    for k, n, m in blocks:
        xk, uk = sol.X[off[k]:off[k] + n + 1], sol.U[off[k]:off[k] + n]
        lx, lu, lend = _error_matrices(n, m)
        xe.append(lx @ xk)
        ue.append(lu @ uk)
        x_end.append(lend @ xk)
    fx = np.asarray(f(np.vstack(xe).T, np.vstack(ue).T, p)).T
    errs = np.empty(sol.mesh.n_intervals)
    pos = 0
    for (k, n, m), xi, xend in zip(blocks, xe, x_end):
        h = b[k + 1] - b[k]
        x_int = xi[0] + 0.5 * h * lgr.integration_matrix(m) @ fx[pos:pos + m]
        pos += m
        errs[k] = np.max(np.abs(x_int - xend) / scale)
    return errs


@functools.lru_cache(maxsize=None)
def _error_matrices(n: int, m: int):
    """Degree-n state / control polynomials evaluated at the m LGR points, and the state at the m support points
    after -1."""
    tau = lgr.points(m)
    return (lgr.lagrange_matrix(lgr.support(n), tau), lgr.lagrange_matrix(lgr.points(n), tau),
            lgr.lagrange_matrix(lgr.support(n), lgr.support(m)[1:]))


def relative_error_scale(sol) -> np.ndarray:
    return np.maximum(np.max(np.abs(sol.X), axis=0), STATE_SCALE)


def control_switches(sol, channels, jump: float, min_length_s: float) -> dict:
    """Intervals holding a control switch: {interval k: split point as a fraction of the interval}. A switch is a
    jump larger than `jump` between neighbouring collocation values of a control channel inside an interval longer
    than min_length_s; the split point is midway between those two collocation points (the largest jump wins)."""
    b, off = sol.interval_times, sol.mesh.offsets
    out = {}
    for k, n in enumerate(sol.mesh.degrees):
        h = b[k + 1] - b[k]
        if n < 2 or h <= min_length_s:
            continue
        u = sol.U[off[k]:off[k] + n][:, list(channels)]
        d = np.abs(np.diff(u, axis=0)).max(axis=1)
        i = int(np.argmax(d))
        if d[i] > jump:
            tau = lgr.points(n)
            out[k] = float(0.5 * (tau[i] + tau[i + 1]) + 1.0) / 2.0
    return out


def refine_mesh(mesh: Mesh, errors: np.ndarray, tol: float, degree_min: int, degree_max: int,
                max_intervals: int, safety: float = 1.0, splits: dict | None = None) -> Mesh:
    """ph refinement (Patterson, Hager & Rao 2015; GPOPS-II's default): for each interval with error e > tol,
    the degree increase that should bring e below tol at a p-convergence rate of N^-P is
        P = ceil(log(e / tol) / log(N)).
    If N + P <= degree_max the degree is raised (the solution is smooth enough for p-refinement); otherwise the
    interval is split into B = max(ceil((N + P) / degree_min), 2) equal intervals of degree degree_min
    (h-refinement where a higher degree does not pay, e.g. around control switches). `safety` < 1 aims below
    tol (the estimate is not monotone in N), which saves refinement iterations. `splits` ({interval: fraction},
    control_switches) splits those intervals at the given point into two of degree degree_min instead."""
    fr, deg = [], []
    for k, (f_k, n, e) in enumerate(zip(mesh.fractions, mesh.degrees, errors)):
        if splits and k in splits:
            a = min(max(splits[k], 0.05), 0.95)
            fr.extend([f_k * a, f_k * (1.0 - a)])
            deg.extend([degree_min, degree_min])
            continue
        if e <= tol:
            fr.append(f_k)
            deg.append(n)
            continue
        p_inc = max(1, int(math.ceil(math.log(e / (safety * tol)) / math.log(max(n, 2)))))
        if n + p_inc <= degree_max:
            fr.append(f_k)
            deg.append(n + p_inc)
        else:
            b = max(int(math.ceil((n + p_inc) / degree_min)), 2)
            fr.extend([f_k / b] * b)
            deg.extend([degree_min] * b)
    if len(deg) > max_intervals:
        raise PlannerConfigError(f"mesh refinement needs {len(deg)} intervals > max_intervals={max_intervals}")
    return Mesh(tuple(fr), tuple(deg))


