"""One table format for node parameters (name, default, description, range, choices), used twice:
`check_values` (pure Python: the runner, the campaign and the core loop) and `declare_parameters` (the ROS
nodes, with descriptors built from the same spec), so a value one refuses, all refuse.

Start-up overrides (--params-file, -p, parameter_overrides): an int for a float parameter is taken as that
float (YAML `k_pl: 1` means 1.0); any other wrong type or an out-of-range value raises ParameterRefused,
whose message names the parameter and the reason. See docs/nodes.md."""
from __future__ import annotations

import array
import math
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


def _coerce(spec: ParamSpec, value):
    """`value` as the spec's type (an int for a float parameter is that float), or ParameterRefused."""
    default = spec.default
    if isinstance(default, bool):
        ok = isinstance(value, bool)
    elif isinstance(default, int):
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif isinstance(default, float):
        if isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        ok = isinstance(value, float)
    elif isinstance(default, str):
        ok = isinstance(value, str)
    elif isinstance(default, (list, tuple)):  # the tables' arrays are double arrays
        ok = isinstance(value, (list, tuple, array.array)) and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
        if ok:
            value = [float(v) for v in value]
    else:
        ok = type(value) is type(default)
    if not ok:
        raise ParameterRefused(f"{spec.name}={value!r}: expected {_kind(default)}, got {_kind(value)}")
    return value


def check_value(spec: ParamSpec, value):
    """The value a node would take for `spec` (coerced), else ParameterRefused naming it and the reason:
    the same type and range rules as `declare_parameters` (and non-finite numbers refused)."""
    value = _coerce(spec, value)
    numbers = value if isinstance(value, list) else [value] if isinstance(value, float) else []
    if any(not math.isfinite(v) for v in numbers):
        raise ParameterRefused(f"{spec.name}={value!r}: must be finite")
    if spec.range is not None and not isinstance(value, (bool, str, list)):
        lo, hi = spec.range
        if not lo <= value <= hi:
            raise ParameterRefused(f"{spec.name}={value!r}: out of range [{lo:g}, {hi:g}]")
    if spec.choices and value not in spec.choices:
        raise ParameterRefused(f"{spec.name}={value!r} is not one of {list(spec.choices)}")
    return value


def check_values(specs: Sequence[ParamSpec], values: dict[str, Any], what: str = "parameter") -> dict[str, Any]:
    """`values` checked against the table (coerced); unknown names and bad values raise ParameterRefused."""
    by_name = {s.name: s for s in specs}
    unknown = sorted(set(values) - set(by_name))
    if unknown:
        raise ParameterRefused(f"unknown {what}(s) {unknown}")
    return {name: check_value(by_name[name], v) for name, v in values.items()}


def defaults(specs: Sequence[ParamSpec]) -> dict[str, Any]:
    return {s.name: (list(s.default) if isinstance(s.default, (list, tuple)) else s.default) for s in specs}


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
