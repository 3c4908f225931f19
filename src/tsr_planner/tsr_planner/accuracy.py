"""The accuracy that matters to a user of a plan: what happens when its controls are flown open loop.

Definition (docs/planner.md, "Accuracy"): the plan's controls are applied as tsr_controller.controller_node applies
u*: a zero-order hold over each control period (0.1 s) of u* sampled at the middle of the period, u*(t_k + dt/2),
clipped to the bounds. The plan's own model is integrated tightly (RK4, `substeps` per period; 8 substeps agree with
32 to < 1e-6 m in C on the chapter scenario) from the plan's x(0). Reported:
    c_miss_m         |C(x_sim(tf)) - C(x_plan(tf))|, distance of the tether point C from the planned capture point
    phi_excess_deg   max over the periods' ends of |phi_sim| - phi_max (<= 0: within the bound)
    final_state_error  x_sim(tf) - x_plan(tf)
The accuracy target of the fast settings: c_miss_m <= 1e-3 and phi_excess_deg <= 0.01.
"""
from __future__ import annotations

import functools
import math

import casadi as ca
import numpy as np

from tsr_plant import model as tsr_model
from tsr_plant.scenario import CONTROL_PERIOD_S

from . import models as planner_models

C_MISS_TARGET_M = 1e-3
PHI_EXCESS_TARGET_DEG = 0.01


@functools.lru_cache(maxsize=None)
def _hold_step(variant: str, substeps: int) -> ca.Function:
    """(x, [u, dt], p) -> x after dt with u held: `substeps` classic RK4 steps (SX, expanded)."""
    f = planner_models.dynamics(variant)
    x, u, dt, p = ca.SX.sym("x", 6), ca.SX.sym("u", 4), ca.SX.sym("dt"), ca.SX.sym("p", 6)
    h = dt / substeps
    xk = x
    for _ in range(substeps):
        k1 = f(xk, u, p)
        k2 = f(xk + 0.5 * h * k1, u, p)
        k3 = f(xk + 0.5 * h * k2, u, p)
        k4 = f(xk + h * k3, u, p)
        xk = xk + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("hold_step", [x, ca.vertcat(u, dt), p], [xk])


@functools.lru_cache(maxsize=None)
def _hold_sequence(variant: str, substeps: int, periods: int) -> ca.Function:
    return _hold_step(variant, substeps).mapaccum("hold_sequence", periods)


def held_controls(solution, cfg, control_period_s: float = CONTROL_PERIOD_S, clip: bool = True):
    """Period start times t_k, lengths dt_k and the held controls u*(t_k + dt_k / 2) (clipped to the bounds)."""
    tf = solution.tf
    n = max(1, int(math.ceil(tf / control_period_s - 1e-9)))
    t_k = np.arange(n) * control_period_s
    dt_k = np.minimum(control_period_s, tf - t_k)
    _, u = solution.evaluate(np.minimum(t_k + 0.5 * dt_k, tf))
    return t_k, dt_k, (np.clip(u, cfg.input_lower, cfg.input_upper) if clip else u)


def resimulate(solution, cfg, control_period_s: float = CONTROL_PERIOD_S, substeps: int = 8,
               clip: bool = True) -> dict:
    """Fly the plan's controls open loop on its model (see the module doc); the accuracy figures. clip=False
    applies the control polynomials as they are (with a short period: the accuracy of the plan itself)."""
    t_k, dt_k, u = held_controls(solution, cfg, control_period_s, clip)
    seq = _hold_sequence(cfg.model, int(substeps), t_k.size)
    xs = np.asarray(seq(solution.X[0], np.vstack([u.T, dt_k[None, :]]), cfg.params.vector())).T  # after each period
    x_end, x_plan = xs[-1], solution.X[-1]
    c_miss = float(np.linalg.norm(tsr_model.point_C(x_end) - tsr_model.point_C(x_plan)))
    phi_excess = math.degrees(float(np.max(np.maximum(xs[:, 4] - cfg.phi_max, cfg.phi_min - xs[:, 4]))))
    return {"c_miss_m": c_miss, "phi_excess_deg": phi_excess, "final_state_error": (x_end - x_plan).tolist(),
            "control_period_s": control_period_s, "periods": int(t_k.size), "substeps": int(substeps), "clip": clip}


def meets_target(figures: dict) -> bool:
    return figures["c_miss_m"] <= C_MISS_TARGET_M and figures["phi_excess_deg"] <= PHI_EXCESS_TARGET_DEG
