"""The programmed path of a G-code program (before blending), for distances and metrics."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .gcode import Move, Program
from .helix import Helix
from .paths import Arc, Curve, Line, evaluate_joined

__all__ = ["ProgramPath"]


def _primitive(m: Move) -> Curve:
    if m.kind in ("rapid", "line"):
        return Line(m.start, m.end)
    assert m.center is not None and m.normal is not None
    rise = float((m.end - m.start) @ m.normal)
    if abs(rise) <= 1e-15:
        return Arc(m.center, m.start, m.normal, math.degrees(m.sweep_rad))
    return Helix(m.center, m.start, m.normal, m.sweep_rad, rise)  # exact, whatever its turns


class ProgramPath(Curve):
    """The union of a program's moves (rapids included) as path primitives; its `length` is
    the programmed length [m] and `distance` the distance to the nearest move (memory and
    time follow the moves and the points, `nearest.PartSet`)."""

    def __init__(self, program: Program) -> None:
        self.program = program
        self.parts = [_primitive(m) for m in program.moves if m.kind != "dwell"]
        if not self.parts:
            raise ValueError(f"{program.name}: the program has no motion")
        self._starts = np.concatenate([[0.0], np.cumsum([p.length for p in self.parts])])
        self.length = float(self._starts[-1])
        self._nearest: Any = None

    def evaluate(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return evaluate_joined(self.parts, self._starts, self._s(s))

    def distance(self, points: np.ndarray) -> np.ndarray:
        from .nearest import PartSet

        if self._nearest is None:
            self._nearest = PartSet(self.parts)
        return self._nearest.distance(points)

    def segments(self) -> list[Curve]:
        return list(self.parts)

    def __repr__(self) -> str:
        return f"ProgramPath({self.program.name!r}, {len(self.parts)} moves)"
