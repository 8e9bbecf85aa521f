"""The programmed path of a G-code program (before blending), for distances and metrics."""

from __future__ import annotations

import math

import numpy as np

from .gcode import Move, Program
from .paths import Arc, Curve, Line, Polyline, evaluate_joined

__all__ = ["ProgramPath"]

_HELIX_STEP_RAD = math.radians(0.25)  # helices are measured as chords of this angle


def _primitive(m: Move) -> Curve:
    if m.kind in ("rapid", "line"):
        return Line(m.start, m.end)
    assert m.center is not None and m.normal is not None
    rise = float((m.end - m.start) @ m.normal)
    if abs(rise) <= 1e-15:
        return Arc(m.center, m.start, m.normal, math.degrees(m.sweep_rad))
    # a helix: a fine polyline (error R (1 - cos(0.125 deg)) < 2.4e-6 R)
    steps = max(2, math.ceil(abs(m.sweep_rad) / _HELIX_STEP_RAD))
    th = np.linspace(0.0, m.sweep_rad, steps + 1)
    e1 = m.start - m.center
    r = float(np.linalg.norm(e1))
    e1 = e1 / r
    e2 = np.cross(m.normal, e1)
    pts = (m.center + r * (np.cos(th)[:, None] * e1 + np.sin(th)[:, None] * e2)
           + (th / m.sweep_rad)[:, None] * rise * m.normal)
    return Polyline(pts)


class ProgramPath(Curve):
    """The union of a program's moves (rapids included) as path primitives; its `length` is
    the programmed length [m] and `distance` the distance to the nearest move."""

    def __init__(self, program: Program) -> None:
        self.program = program
        self.parts = [_primitive(m) for m in program.moves if m.kind != "dwell"]
        if not self.parts:
            raise ValueError(f"{program.name}: the program has no motion")
        self.length = float(sum(p.length for p in self.parts))

    def evaluate(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        starts = np.concatenate([[0.0], np.cumsum([p.length for p in self.parts])])
        return evaluate_joined(self.parts, starts, self._s(s))

    def distance(self, points: np.ndarray) -> np.ndarray:
        return np.min([p.distance(points) for p in self.parts], axis=0)

    def segments(self) -> list[Curve]:
        return list(self.parts)

    def __repr__(self) -> str:
        return f"ProgramPath({self.program.name!r}, {len(self.parts)} moves)"
