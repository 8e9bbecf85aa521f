"""rclpy declarations generated from a node's parameter `Schema` (mill_common.paramschema).

Each parameter is declared with its type, description (unit and choices included), real
range (`floating_point_range` / `integer_range`, only where a bound exists), choices in
`additional_constraints` and `read_only` for parameters read once at start. The value a
user gave (command line, params file with `/**:` or per-node sections, or overrides) is
checked by the schema first, so a bad one is one line naming the parameter; an integer is
accepted for a double (`-p rate_hz:=500`), and for a choice parameter listing `y` the
boolean that YAML makes of a bare `y`/`Y` (`-p axis:=y`) reads as `y`, with a note.
"""

from __future__ import annotations

import math
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
)
from rclpy.node import Node

from mill_common.paramschema import INT64_MAX, Param, ParameterError, Schema

__all__ = ["ParameterError", "declare", "declare_one", "descriptor"]

_ROS_TYPES = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
              float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING}


def descriptor(p: Param) -> ParameterDescriptor:
    """The ParameterDescriptor of one schema entry."""
    d = ParameterDescriptor(name=p.name, type=_ROS_TYPES[p.type], description=p.text(),
                            read_only=p.read_only)
    lo, hi = p.lower, p.max
    if p.type is float and (lo is not None or hi is not None):
        d.floating_point_range = [FloatingPointRange(
            from_value=float(lo) if lo is not None else -math.inf,
            to_value=float(hi) if hi is not None else math.inf, step=0.0)]
    elif p.type is int and (lo is not None or hi is not None):
        d.integer_range = [IntegerRange(from_value=int(lo) if lo is not None else -INT64_MAX,
                                        to_value=int(hi) if hi is not None else INT64_MAX,
                                        step=1)]
    constraints = []
    if p.positive:
        constraints.append("> 0")
    if p.choices:
        constraints.append(f"one of: {', '.join(p.choices)}")
    d.additional_constraints = "; ".join(constraints)
    return d


def _given(node: Node, p: Param) -> tuple[bool, Any]:
    """(given, value) of the user's override of `p` (rclpy keeps the overrides of the
    command line, params files and constructor in Node._parameter_overrides)."""
    over = getattr(node, "_parameter_overrides", {}).get(p.name)
    if over is None:
        return False, None
    return True, over.value


def declare_one(node: Node, p: Param) -> Any:
    """Declare one parameter on `node`; return its checked value."""
    given, value = _given(node, p)
    if not given:
        value = p.default
    elif p.type is str and value is True and "y" in p.choices:
        node.get_logger().info(f"parameter {p.name}: read the boolean true that YAML makes "
                               "of a bare y as 'y'")
        value = "y"
    value = p.check(value)
    try:
        node.declare_parameter(p.name, value, descriptor(p), ignore_override=True)
    except Exception as exc:  # rclpy raises several types for refused values
        raise ParameterError(f"parameter {p.name}: {exc}") from None
    return value


def declare(node: Node, schema: Schema) -> dict[str, Any]:
    """Declare every parameter of `schema` on `node`; return {name: checked value}."""
    return {p.name: declare_one(node, p) for p in schema}
