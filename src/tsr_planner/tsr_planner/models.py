"""Dynamics the planner can use: the project's model variants (tsr_plant.model) and, for validation, other models
written in the same layout (x = 6 states, u = [l_ddot0, F_Bx, F_Bz, F_M], p = the 6 model parameters).

`register(name, dynamics)` adds one; `double_integrator()` is the minimum-fuel check of docs/planner.md: the
position/velocity pair sits in the (l, l_dot) slots and F_Bx is its acceleration [m/s^2]; the other states are
constant and the other inputs do nothing. Models that are not tsr_plant variants get no tether-kinematics check and
no tension constraint.
"""
from __future__ import annotations

import casadi as ca

from tsr_plant import model as tsr_model

_REGISTERED: dict[str, ca.Function] = {}


def register(name: str, dynamics: ca.Function) -> str:
    """Make `dynamics` (x[6], u[4], p[6]) -> xdot[6] available as PlannerConfig(model=name)."""
    if name in tsr_model.VARIANTS:
        raise ValueError(f"{name!r} is a tsr_plant model variant")
    if dynamics.size1_in(0) != 6 or dynamics.size1_in(1) != 4 or dynamics.size1_out(0) != 6:
        raise ValueError("dynamics must map (x[6], u[4], p[6]) -> xdot[6]")
    _REGISTERED[name] = dynamics
    return name


def variants() -> tuple:
    return tuple(tsr_model.VARIANTS) + tuple(_REGISTERED)


def is_tsr(variant: str) -> bool:
    return variant in tsr_model.VARIANTS


def dynamics(variant: str) -> ca.Function:
    return _REGISTERED[variant] if variant in _REGISTERED else tsr_model.dynamics(variant)


def double_integrator() -> str:
    """Register and return "double_integrator": s_ddot = F_Bx (s, s_dot in the l, l_dot slots)."""
    x, u, p = ca.SX.sym("x", 6), ca.SX.sym("u", 4), ca.SX.sym("p", 6)
    xdot = ca.vertcat(x[1], u[1], 0, 0, 0, 0)
    return register("double_integrator", ca.Function("double_integrator", [x, u, p], [xdot], ["x", "u", "p"],
                                                     ["xdot"]))
