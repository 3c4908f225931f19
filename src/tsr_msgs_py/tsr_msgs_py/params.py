"""Declare ROS parameters from one table (name, default, description, range), with descriptors.

Start-up overrides (--params-file, -p, parameter_overrides): an int for a float parameter is taken as that
float (YAML `k_pl: 1` means 1.0); any other wrong type or an out-of-range value raises ParameterRefused,
whose message names the parameter and the reason. See docs/nodes.md."""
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


class ParameterRefused(ValueError):
    """A start-up parameter value the node cannot take; the message names the parameter and the reason."""


_KINDS = {bool: "a bool", int: "an integer", float: "a float", str: "a string"}


def _kind(value) -> str:
    return _KINDS.get(type(value), f"a {type(value).__name__}")


def _range_text(descriptor) -> str | None:
    ranges = list(descriptor.floating_point_range) or list(descriptor.integer_range)
    if not ranges:
        return None
    return f"out of range [{ranges[0].from_value:g}, {ranges[0].to_value:g}]"


# name -> value of the overrides that differ from the defaults, as declared in this process: a refusal
# that comes from a check across parameters (min > max) names them with this (node_main)
non_default_overrides: dict[str, Any] = {}


def declare_checked(node, name: str, default, descriptor):
    """node.declare_parameter(name, default, descriptor) with the start-up rules above."""
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
    from rclpy.parameter import Parameter

    overrides = node._parameter_overrides  # rclpy's merged params-file / -p / constructor overrides
    given = overrides[name].value if name in overrides else default
    if isinstance(default, float) and type(given) is int:  # not bool
        given = float(given)
        overrides[name] = Parameter(name, value=given)
    if given != default:
        non_default_overrides[name] = given
    try:
        return node.declare_parameter(name, default, descriptor)
    except InvalidParameterTypeException:
        raise ParameterRefused(f"{name}={given!r}: expected {_kind(default)}, got {_kind(given)}") from None
    except InvalidParameterValueException as exc:
        reason = _range_text(descriptor) or str(exc)
        raise ParameterRefused(f"{name}={given!r}: {reason}") from None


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
        values[spec.name] = declare_checked(node, spec.name, spec.default, d).value
    return values


def check_choices(specs: Sequence[ParamSpec], values: dict[str, Any]) -> str | None:
    """Reason why a value is not among its spec's choices, or None."""
    for spec in specs:
        if spec.choices and spec.name in values and values[spec.name] not in spec.choices:
            return f"{spec.name}={values[spec.name]!r} is not one of {list(spec.choices)}"
    return None
