"""Declare ROS parameters from one table (name, default, description, range), with descriptors."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: Any
    description: str
    range: tuple[float, float] | None = None  # inclusive; floats or ints per default's type
    choices: Sequence[str] | None = None


def declare_parameters(node, specs: Sequence[ParamSpec]) -> dict[str, Any]:
    """Declare every spec on the node; returns the current values (overrides from YAML / -p applied)."""
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

    values = {}
    for spec in specs:
        desc = spec.description
        if spec.choices:
            desc += f" (one of: {', '.join(spec.choices)})"
        d = ParameterDescriptor(name=spec.name, description=desc)
        if spec.range is not None:
            lo, hi = spec.range
            if isinstance(spec.default, bool):
                pass
            elif isinstance(spec.default, int):
                d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
            else:
                d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
        values[spec.name] = node.declare_parameter(spec.name, spec.default, d).value
    return values


def check_choices(specs: Sequence[ParamSpec], values: dict[str, Any]) -> str | None:
    """Reason why a value is not among its spec's choices, or None."""
    for spec in specs:
        if spec.choices and spec.name in values and values[spec.name] not in spec.choices:
            return f"{spec.name}={values[spec.name]!r} is not one of {list(spec.choices)}"
    return None
