"""Run metrics from arrays, one definition for `tsr-sil` summaries and `tsr-report` bag reports.

Inputs: state times t (N,), states x (N, 6), the inputs applied over [t_k, t_k+1) u (N-1 or N, 4),
optionally the trajectory the run tracked. Fuel is integral |F| dt per thruster (zero-order hold).
"""
from __future__ import annotations

import json
import math

import numpy as np

# Mirrors of tsr_plant.scenario (this package must not depend on tsr_plant); a test keeps them equal.
CAPTURE_POINT_XZ_M = (1000.0, -1000.0)
PLANT_LOWER = np.array([-0.2, -0.2, -0.2, -0.2])
PLANT_UPPER = np.array([0.1, 0.2, 0.2, 0.2])
THRUSTERS = ("F_Bx", "F_Bz", "F_M")


def points_c_b(x: np.ndarray, d: float) -> tuple[np.ndarray, np.ndarray]:
    """Point C and robot centre B, (N, 2) each, in the orbital x-z plane."""
    l, th, ph = x[:, 0], x[:, 2], x[:, 4]
    c = np.column_stack([l * np.cos(th), -l * np.sin(th)])
    return c, c + d * np.column_stack([np.cos(ph), -np.sin(ph)])


def tracking_errors(t: np.ndarray, x: np.ndarray, trajectory) -> np.ndarray:
    """x - x*(t) (N, 6), the reference sampled at t - trajectory.start_time (the trajectory's own Sampler when it
    has one: the same numbers as sample(), without an array per state)."""
    start = trajectory.start_time
    sampler = getattr(trajectory, "sampler", None)
    if sampler is not None:
        state = sampler.state
        ref = np.array([state(tk - start) for tk in t.tolist()]).reshape(-1, 6)
    else:
        ref = np.array([trajectory.sample(float(tk) - start)[0] for tk in t]).reshape(-1, 6)
    return x - ref


def fuel(t: np.ndarray, u: np.ndarray) -> dict[str, float]:
    """Integral of |F| per thruster [N s], total, and J = integral of (sum F^2) / 2 [N^2 s]."""
    dt = np.diff(t)
    uu = u[: dt.size]
    out = {name: float(np.sum(np.abs(uu[:, i + 1]) * dt)) for i, name in enumerate(THRUSTERS)}
    out["total"] = sum(out[n] for n in THRUSTERS)
    out["J"] = float(np.sum(0.5 * np.sum(uu[:, 1:] ** 2, axis=1) * dt))
    return out


def trajectory_fuel(trajectory) -> dict[str, float]:
    """Fuel of a plan's u* alone: integral |F| dt per thruster (trapezoid on its samples), total, J."""
    t, u = trajectory.t, trajectory.u
    out = {name: float(np.trapezoid(np.abs(u[:, i + 1]), t)) for i, name in enumerate(THRUSTERS)}
    out["total"] = sum(out[n] for n in THRUSTERS)
    out["J"] = float(np.trapezoid(0.5 * np.sum(u[:, 1:] ** 2, axis=1), t))
    return out


def saturation_percent(u: np.ndarray, lower=PLANT_LOWER, upper=PLANT_UPPER, tol=1e-12) -> dict[str, float]:
    """Share of control periods [%] at which each applied input sat on a plant limit (the controller
    clips before sending, so the limit is where saturation shows; a planned input on the limit counts)."""
    names = ("l_ddot0", *THRUSTERS)
    at = (u <= lower + tol) | (u >= upper - tol)
    n = max(1, u.shape[0])
    return {name: 100.0 * float(np.sum(at[:, i])) / n for i, name in enumerate(names)}


def settling_time(t: np.ndarray, err: np.ndarray, threshold: float) -> float:
    """First time after which |err| stays below threshold (nan if it never settles; JSON: null, see dumps)."""
    above = np.nonzero(np.abs(err) > threshold)[0]
    if above.size == 0:
        return float(t[0])
    if above[-1] == err.size - 1:
        return math.nan
    return float(t[above[-1] + 1])


def summary(t, x, u, d: float, trajectory=None, capture_xz=CAPTURE_POINT_XZ_M, settle_m: float = 0.05) -> dict:
    """The run summary: final errors of C and B to the capture point, tracking errors, fuel, saturation."""
    t, x, u = np.asarray(t, float), np.asarray(x, float), np.asarray(u, float)
    c, b = points_c_b(x, d)
    cap = np.asarray(capture_xz, dtype=float)
    out = {
        "sim_time_s": float(t[-1] - t[0]),
        "steps": int(t.size - 1),
        "final_state": x[-1].tolist(),
        "final_error_C_m": float(np.linalg.norm(c[-1] - cap)),
        "final_error_B_m": float(np.linalg.norm(b[-1] - cap)),
        "fuel": fuel(t, u),
        "saturation_percent": saturation_percent(u),
    }
    if trajectory is not None:
        e = tracking_errors(t, x, trajectory)
        for i, name in ((0, "l"), (2, "theta"), (4, "phi")):
            out[f"max_error_{name}"] = float(np.max(np.abs(e[:, i])))
            out[f"rms_error_{name}"] = float(np.sqrt(np.mean(e[:, i] ** 2)))
            out[f"final_error_{name}"] = float(e[-1, i])
        out["plan_fuel"] = trajectory_fuel(trajectory)
        ref_end = trajectory.x[-1]
        c_ref = np.array([ref_end[0] * math.cos(ref_end[2]), -ref_end[0] * math.sin(ref_end[2])])
        out["final_error_C_to_plan_end_m"] = float(np.linalg.norm(c[-1] - c_ref))
        pos_err = np.linalg.norm(c - points_c_b(x - e, d)[0], axis=1)
        out["max_position_error_C_m"] = float(pos_err.max())
        out["settling_time_s"] = settling_time(t, pos_err, settle_m)  # C within settle_m of C*(t) from then on
    return out


def json_safe(obj):
    """`obj` with every non-finite float (a run that never settles: nan) as None and numpy scalars / arrays as
    plain Python, so that it is strict JSON."""
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    return obj


def dumps(obj, **kwargs) -> str:
    """Strict JSON of a summary (NaN / Infinity -> null; json.dumps(allow_nan=False) guards the rest)."""
    return json.dumps(json_safe(obj), allow_nan=False, **kwargs)
