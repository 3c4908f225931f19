"""Clohessy-Wiltshire relative motion in the orbital frame and the minimum-energy transfer of a point.

State X = [x, z, v_x, v_z]; maneuvering acceleration a (README: A = (x'' - 2w z', z'' + 2w x' - 3w^2 z) = F/m):
  x'' = 2w z' + a_x,   z'' = -2w x' + 3w^2 z + a_z.
Minimum of integral |a|^2 dt from X0 to Xf over [0, t_f]: Pontryagin gives X' = A X + B B^T lam,
lam' = -A^T lam, a = B^T lam; lam(0) from the two-point condition, solved exactly with the matrix exponential."""
from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm


def cw_matrices(omega: float) -> tuple[np.ndarray, np.ndarray]:
    a = np.zeros((4, 4))
    a[0, 2] = a[1, 3] = 1.0
    a[2, 3] = 2 * omega
    a[3, 2] = -2 * omega
    a[3, 1] = 3 * omega**2
    b = np.vstack([np.zeros((2, 2)), np.eye(2)])
    return a, b


def cw_drift(r, v, omega: float) -> np.ndarray:
    """Acceleration of a free point in the orbital frame (x'', z'') at (r, v)."""
    return np.array([2 * omega * v[1], -2 * omega * v[0] + 3 * omega**2 * r[1]])


class MinEnergyTransfer:
    """The minimum-energy CW transfer X0 -> Xf in t_f, tabulated on a grid of step dt (exact between
    grid points by the matrix exponential; sampled linearly in between)."""

    def __init__(self, x0, xf, t_f: float, omega: float, dt: float = 0.05):
        if not (t_f > 0 and math.isfinite(t_f)):
            raise ValueError(f"transfer time t_f={t_f} must be > 0")
        a, b = cw_matrices(omega)
        h = np.block([[a, b @ b.T], [np.zeros((4, 4)), -a.T]])
        m = expm(h * t_f)
        x0, xf = np.asarray(x0, float), np.asarray(xf, float)
        lam0 = np.linalg.solve(m[:4, 4:], xf - m[:4, :4] @ x0)
        n = int(math.ceil(t_f / dt))
        self.dt, self.t_f, self.omega = t_f / n, float(t_f), float(omega)
        step = expm(h * self.dt)
        z = np.concatenate([x0, lam0])
        rows = [z]
        for _ in range(n):
            z = step @ z
            rows.append(z)
        zz = np.array(rows)
        self.X = zz[:, :4]
        self.a = zz[:, 6:8]  # B^T lam = lam[2:4]
        self.X[-1] = xf  # remove round-off at the end

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(r, v, a_control) at t (held at the ends: at rest at Xf with zero control after t_f)."""
        if t >= self.t_f:
            return self.X[-1, :2].copy(), self.X[-1, 2:].copy(), np.zeros(2)
        s = max(t, 0.0) / self.dt
        k = min(int(s), self.X.shape[0] - 2)
        f = s - k
        xx = (1 - f) * self.X[k] + f * self.X[k + 1]
        aa = (1 - f) * self.a[k] + f * self.a[k + 1]
        return xx[:2], xx[2:], aa

    def peak_control(self) -> float:
        return float(np.max(np.linalg.norm(self.a, axis=1)))
