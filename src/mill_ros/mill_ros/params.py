"""Declared, described and validated node parameters (one line per bad value, exit 2)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node

from mill_common import contract as c

__all__ = ["ParameterError", "Params"]


class ParameterError(ValueError):
    """A node parameter is invalid: one line, the node exits with status 2."""


class Params:
    """Declares typed, described, range-checked parameters and validates them at start."""

    def __init__(self, node: Node) -> None:
        self.node = node

    def _declare(self, name: str, default: Any, description: str, **kw: Any) -> Any:
        desc = ParameterDescriptor(description=description, **kw)
        try:
            value = self.node.declare_parameter(name, default, desc).value
        except Exception as exc:  # rclpy raises several types for bad overrides
            raise ParameterError(f"parameter {name}: {exc}") from None
        return value

    def string(self, name: str, default: str, description: str,
               choices: Sequence[str] | None = None) -> str:
        v = self._declare(name, default, description)
        if not isinstance(v, str):
            raise ParameterError(f"parameter {name}: expected a string, got {v!r}")
        if choices is not None and v not in choices:
            raise ParameterError(f"parameter {name}: {v!r} is not one of: {', '.join(choices)}")
        return v

    def number(self, name: str, default: float, description: str, lo: float = -math.inf,
               hi: float = math.inf, positive: bool = False) -> float:
        rng = FloatingPointRange(from_value=max(lo, -1e300), to_value=min(hi, 1e300), step=0.0)
        v = self._declare(name, float(default), description, floating_point_range=[rng])
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ParameterError(f"parameter {name}: expected a finite number, got {v!r}")
        if positive and not v > 0:
            raise ParameterError(f"parameter {name}: must be > 0, got {v:g}")
        if not lo <= v <= hi:
            raise ParameterError(f"parameter {name}: must be in [{lo:g}, {hi:g}], got {v:g}")
        return float(v)

    def integer(self, name: str, default: int, description: str, lo: int = 0,
                hi: int = 2**62) -> int:
        rng = IntegerRange(from_value=lo, to_value=hi, step=1)
        v = self._declare(name, int(default), description, integer_range=[rng])
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            raise ParameterError(f"parameter {name}: expected an integer in [{lo}, {hi}], "
                                 f"got {v!r}")
        return v

    def boolean(self, name: str, default: bool, description: str) -> bool:
        v = self._declare(name, bool(default), description)
        if not isinstance(v, bool):
            raise ParameterError(f"parameter {name}: expected true or false, got {v!r}")
        return v

    def axis(self) -> str:
        return self.string("axis", "x", "axis this node controls (x, y or z)", c.AXES)


