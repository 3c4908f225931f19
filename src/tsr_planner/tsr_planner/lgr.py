"""Legendre-Gauss-Radau (LGR) collocation on the reference interval tau in [-1, 1].

Conventions (GPOPS-II): an interval of degree N has N LGR collocation points tau_0 = -1 < ... < tau_{N-1} < 1;
the state is a Lagrange polynomial of degree N on the N + 1 support points (the collocation points plus the
non-collocated end tau_N = +1), the control a polynomial of degree N - 1 on the N collocation points.
All functions are pure numpy and cached by degree.
"""
from __future__ import annotations

import functools

import numpy as np
from numpy.polynomial import legendre as npleg


@functools.lru_cache(maxsize=None)
def points(n: int) -> np.ndarray:
    """The n LGR points: roots of P_{n-1} + P_n, including -1 (ascending)."""
    if n < 1:
        raise ValueError(f"LGR degree {n} must be >= 1")
    if n == 1:
        return np.array([-1.0])
    c = np.zeros(n + 1)
    c[n - 1] = 1.0
    c[n] = 1.0
    tau = np.sort(np.real(npleg.legroots(c)))
    tau[0] = -1.0
    # one Newton polish of the interior roots
    dc = npleg.legder(c)
    tau[1:] -= npleg.legval(tau[1:], c) / npleg.legval(tau[1:], dc)
    tau.setflags(write=False)
    return tau


@functools.lru_cache(maxsize=None)
def weights(n: int) -> np.ndarray:
    """LGR quadrature weights (exact for polynomials of degree 2n - 2 on [-1, 1])."""
    tau = points(n)
    pn1 = npleg.legval(tau, np.eye(n)[n - 1]) if n >= 1 else np.ones(1)
    w = (1.0 - tau) / (n**2 * pn1**2)
    w[0] = 2.0 / n**2
    w.setflags(write=False)
    return w


@functools.lru_cache(maxsize=None)
def support(n: int) -> np.ndarray:
    """State support points: the n LGR points and +1."""
    s = np.append(points(n), 1.0)
    s.setflags(write=False)
    return s


def barycentric_weights(nodes: np.ndarray) -> np.ndarray:
    diff = nodes[:, None] - nodes[None, :]
    np.fill_diagonal(diff, 1.0)
    return 1.0 / np.prod(diff, axis=1)


def lagrange_matrix(nodes: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Matrix L (len(at), len(nodes)) with L @ values = interpolating polynomial evaluated at `at`."""
    nodes = np.asarray(nodes, dtype=float)
    at = np.asarray(at, dtype=float).reshape(-1)
    bw = barycentric_weights(nodes)
    diff = at[:, None] - nodes[None, :]
    exact = np.isclose(diff, 0.0, atol=1e-14, rtol=0.0)
    diff[exact] = 1.0
    terms = bw[None, :] / diff
    mat = terms / np.sum(terms, axis=1, keepdims=True)
    rows = np.any(exact, axis=1)
    if np.any(rows):
        mat[rows] = exact[rows].astype(float)
    return mat


def differentiation_matrix(nodes: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Matrix D (len(at), len(nodes)): derivative of the interpolating polynomial at `at`."""
    nodes = np.asarray(nodes, dtype=float)
    m = nodes.size
    bw = barycentric_weights(nodes)
    # derivative matrix on the nodes themselves, then interpolate the derivative (degree m - 2) to `at`
    dn = np.zeros((m, m))
    for i in range(m):
        for j in range(m):
            if i != j:
                dn[i, j] = bw[j] / bw[i] / (nodes[i] - nodes[j])
        dn[i, i] = -np.sum(dn[i])
    return lagrange_matrix(nodes, at) @ dn


@functools.lru_cache(maxsize=None)
def radau_differentiation(n: int) -> np.ndarray:
    """D (n, n + 1): dX/dtau at the n collocation points from X at the n + 1 support points."""
    d = differentiation_matrix(support(n), points(n))
    d.setflags(write=False)
    return d


@functools.lru_cache(maxsize=None)
def integration_matrix(m: int) -> np.ndarray:
    """I (m, m): I[j, l] = integral from -1 to s_{j+1} of the l-th Lagrange basis on the m LGR points,
    where s = (tau_1, ..., tau_{m-1}, +1) are the support points after -1."""
    tau = points(m)
    ends = support(m)[1:]
    mat = np.zeros((m, m))
    for l_idx in range(m):
        vals = np.zeros(m)
        vals[l_idx] = 1.0
        coef = npleg.legfit(tau, vals, m - 1)
        integ = npleg.legint(coef, lbnd=-1.0)
        mat[:, l_idx] = npleg.legval(ends, integ)
    mat.setflags(write=False)
    return mat
