"""Planner exceptions."""


class PlannerConfigError(ValueError):
    """A planner setting, bound or boundary condition is not acceptable; the message says why."""
