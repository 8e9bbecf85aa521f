"""Declarative node parameter schemas (in the style of generate_parameter_library's YAML).

A node's parameters are one `Schema`: per parameter its name, type, unit, default, range,
choices, description and whether it is read only at start. ROS-free: `mill_ros.params`
turns a schema into rclpy declarations with real descriptors, and the graph runner checks
every parameter it writes into the params file through `Schema.check` (an unknown name, a
wrong type or a value out of range is refused at plan time), so the file, the declarations
and the checks cannot disagree. Each node's schema lives in the `node_params` module of its
package. Every value is checked here, with one line naming the parameter on failure.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any, cast

__all__ = ["Param", "Schema", "ParameterError", "INT64_MAX", "INT64_MIN"]

INT64_MAX = 2**63 - 1  # a ROS integer parameter is an int64
INT64_MIN = -INT64_MAX - 1
_TYPES = (bool, int, float, str)


class ParameterError(ValueError):
    """A node parameter is invalid: one line, the node exits with status 2."""


@dataclass(frozen=True)
class Param:
    """One parameter. `min`/`max` are inclusive; `positive` asks for > 0."""

    name: str
    type: type  # bool, int, float or str
    default: Any
    description: str
    unit: str = ""  # SI unit of a number ("Hz", "s", "V", "m"), "" when none
    min: float | None = None
    max: float | None = None
    positive: bool = False
    choices: tuple[str, ...] = ()
    read_only: bool = True  # read once at start: changing it later would do nothing

    def __post_init__(self) -> None:
        if self.type not in _TYPES:
            raise TypeError(f"parameter {self.name}: type must be one of bool, int, float, str")
        self.check(self.default)

    @property
    def lower(self) -> float | None:
        """The lower bound a descriptor shows (0 for `positive`)."""
        if self.positive:
            return max(0.0, self.min) if self.min is not None else 0.0
        return self.min

    def int_range(self) -> tuple[int, int]:
        """(lowest, highest) value of an integer parameter, inclusive: its bounds within the
        int64 range of a ROS integer parameter."""
        if self.type is not int:
            raise TypeError(f"parameter {self.name} is not an integer")
        lo = INT64_MIN if self.lower is None else max(math.ceil(self.lower), INT64_MIN)
        hi = INT64_MAX if self.max is None else min(math.floor(self.max), INT64_MAX)
        return (max(lo, 1) if self.positive else lo), hi

    def text(self) -> str:
        """The description with unit, range and choices, as `ros2 param describe` shows."""
        out = self.description + (f" [{self.unit}]" if self.unit else "")
        if self.choices:
            out += f"; one of: {', '.join(self.choices)}"
        return out

    def range_text(self) -> str:
        lo = "> 0" if self.positive else (f">= {self.min:g}" if self.min is not None else "")
        hi = f"<= {self.max:g}" if self.max is not None else ""
        return " and ".join(s for s in (lo, hi) if s)

    def check(self, value: Any) -> Any:
        """`value` as this parameter's type (an integer is accepted for a float), or raise."""
        t = self.type
        if t is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if t is int and isinstance(value, bool) or not isinstance(value, t):
            raise ParameterError(f"parameter {self.name}: expected {_kind(t)}, got {value!r}")
        if t is int and not INT64_MIN <= cast(int, value) <= INT64_MAX:
            raise ParameterError(f"parameter {self.name}: must be within the 64-bit integer "
                                 f"range ({INT64_MIN}..{INT64_MAX}), got {value!r}")
        if t in (int, float):
            num = float(cast(float, value))  # an int or float by the check above
            if t is float and not math.isfinite(num):
                raise ParameterError(f"parameter {self.name}: expected a finite number, got "
                                     f"{value!r}")
            if (self.positive and not num > 0 or self.min is not None and num < self.min
                    or self.max is not None and num > self.max):
                raise ParameterError(f"parameter {self.name}: must be {self.range_text()}, got "
                                     f"{value!r}")
        if self.choices and value not in self.choices:
            raise ParameterError(f"parameter {self.name}: {value!r} is not one of: "
                                 f"{', '.join(self.choices)}")
        return value


def _kind(t: type) -> str:
    return {bool: "true or false", int: "an integer", float: "a number",
            str: "a string"}[t]


class Schema:
    """The parameters of one node, in declaration order."""

    def __init__(self, *params: Param) -> None:
        self.params = params
        self.by_name = {p.name: p for p in params}
        if len(self.by_name) != len(params):
            raise ValueError("duplicate parameter names in a schema")

    def __iter__(self):
        return iter(self.params)

    def __add__(self, other: Schema) -> Schema:
        return Schema(*self.params, *other.params)

    def names(self) -> list[str]:
        return [p.name for p in self.params]

    def defaults(self) -> dict[str, Any]:
        return {p.name: p.default for p in self.params}

    def check(self, values: Mapping[str, Any]) -> dict[str, Any]:
        """`values` (a subset of the parameters) checked and typed, in schema order; an
        unknown name is refused (the params file may hold only declared parameters)."""
        unknown = [k for k in values if k not in self.by_name]
        if unknown:
            raise ParameterError(f"unknown parameter {unknown[0]!r}; declared: "
                                 f"{', '.join(self.names())}")
        return {p.name: p.check(values[p.name]) for p in self.params if p.name in values}

    def only(self, names: Iterable[str]) -> Schema:
        keep = set(names)
        return Schema(*(p for p in self.params if p.name in keep))

    def without(self, names: Iterable[str]) -> Schema:
        drop = set(names)
        return Schema(*(p for p in self.params if p.name not in drop))
