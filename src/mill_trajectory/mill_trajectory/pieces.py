"""A program's moves as tangent-joined path pieces: lines, arcs, helices, corner blends, dwells.

Every piece is one helix form p(s) = c + R (cos(w s) e1 + sin(w s) e2) + s u, s in [0, L]
[m] (a line: R = 0, u its direction; a planar arc: u = 0, |R w| = 1), with its speed limit
[m/s] and whether the motion stops at its end. Corners between two lines under G64 are
rounded by a circular blend that leaves the corner by at most the P tolerance (LinuxCNC's
tolerance meaning), taking at most half of either line; other corners (line-arc, arc-arc,
G61, turns sharper than `stop_turn_deg`) are passed at rest unless the two are tangent.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .gcode import Move, Program

__all__ = ["MotionLimits", "Pieces", "build_pieces", "TANGENT_RAD", "COLLINEAR_RAD"]

# Two directions closer than this [rad] are the same: the corner needs no blend.
COLLINEAR_RAD = 1e-9
# A line-arc or arc-arc junction within this angle [rad] is passed without stopping.
TANGENT_RAD = 1e-6


@dataclass(frozen=True)
class MotionLimits:
    """Machine limits along the path: feed [m/s] (F above it is clipped), rapid [m/s] (G0),
    acceleration [m/s^2] and jerk [m/s^3] (tangential, and centripetal on curves: v^2/rho,
    v^3/rho^2), and the turn [deg] above which a corner is always passed at rest."""

    feed: float
    rapid: float
    acceleration: float
    jerk: float
    stop_turn_deg: float = 120.0

    def __post_init__(self) -> None:
        for name in ("feed", "rapid", "acceleration", "jerk", "stop_turn_deg"):
            v = float(getattr(self, name))
            if not math.isfinite(v) or v <= 0.0:
                raise ValueError(f"planner: {name} must be finite and > 0, got {v!r}")


@dataclass
class Pieces:
    """Column arrays, one row per piece (see the module docstring for the helix form)."""

    c: list[np.ndarray] = field(default_factory=list)
    e1: list[np.ndarray] = field(default_factory=list)
    e2: list[np.ndarray] = field(default_factory=list)
    u: list[np.ndarray] = field(default_factory=list)
    radius: list[float] = field(default_factory=list)
    omega: list[float] = field(default_factory=list)  # rad/m
    length: list[float] = field(default_factory=list)
    vmax: list[float] = field(default_factory=list)
    stop_after: list[bool] = field(default_factory=list)
    dwell_s: list[float] = field(default_factory=list)
    line: list[int] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    def add(self, c, e1, e2, u, radius: float, omega: float, length: float, vmax: float,
            line: int, dwell_s: float = 0.0) -> None:
        self.c.append(np.asarray(c, dtype=float))
        self.e1.append(np.asarray(e1, dtype=float))
        self.e2.append(np.asarray(e2, dtype=float))
        self.u.append(np.asarray(u, dtype=float))
        self.radius.append(float(radius))
        self.omega.append(float(omega))
        self.length.append(float(length))
        self.vmax.append(float(vmax))
        self.stop_after.append(False)
        self.dwell_s.append(float(dwell_s))
        self.line.append(line)

    def __len__(self) -> int:
        return len(self.length)


_ZERO = np.zeros(3)


def _curve_speed(rho: float, lim: MotionLimits) -> float:
    """Speed limit [m/s] on a curve of radius of curvature rho [m]: v^2/rho <= a, v^3/rho^2 <= j."""
    return min(math.sqrt(lim.acceleration * rho), (lim.jerk * rho * rho) ** (1.0 / 3.0))


def _feed(mv: Move, lim: MotionLimits, warned: set[int], out: Pieces, name: str) -> float:
    if mv.kind == "rapid":
        return lim.rapid
    if mv.feed_m_s > lim.feed * (1.0 + 1e-12):
        if mv.line not in warned:
            warned.add(mv.line)
            out.warnings.append(f"{name}:{mv.line}: F {mv.feed_m_s * 6e4:g} mm/min is above the "
                                f"feed limit {lim.feed * 6e4:g} mm/min: clipped")
        return lim.feed
    return mv.feed_m_s


def _arc_form(mv: Move) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, float,
                                 float]:
    """(c, e1, e2, u, R, w, L) of an arc or helix move."""
    n = mv.normal
    assert n is not None and mv.center is not None
    radial = mv.start - mv.center
    radial = radial - (radial @ n) * n
    r = float(np.linalg.norm(radial))
    e1 = radial / r
    e2 = np.cross(n, e1)
    rise = float((mv.end - mv.start) @ n)
    length = math.hypot(r * mv.sweep_rad, rise)
    c = mv.start - r * e1  # the centre at the start's height
    return c, e1, e2, n * (rise / length), r, mv.sweep_rad / length, length


def _direction_at(pieces: Pieces, i: int, at_end: bool) -> np.ndarray:
    s = pieces.length[i] if at_end else 0.0
    r, w = pieces.radius[i], pieces.omega[i]
    return r * w * (-math.sin(w * s) * pieces.e1[i] + math.cos(w * s) * pieces.e2[i]) + pieces.u[i]


def build_pieces(program: Program, lim: MotionLimits) -> Pieces:
    """The program's moves as pieces with blends, speed limits and stops."""
    out = Pieces()
    warned: set[int] = set()
    moves = program.moves
    # Per move: its raw piece (index into out) before corner trimming.
    raw = Pieces()
    for mv in moves:
        if mv.kind == "dwell":
            raw.add(mv.start, _ZERO, _ZERO, _ZERO, 0.0, 0.0, 0.0, 0.0, mv.line, mv.dwell_s)
        elif mv.kind in ("rapid", "line"):
            d = mv.end - mv.start
            length = float(np.linalg.norm(d))
            raw.add(mv.start, _ZERO, _ZERO, d / length, 0.0, 0.0, length,
                    _feed(mv, lim, warned, out, program.name), mv.line)
        else:
            c, e1, e2, u, r, w, length = _arc_form(mv)
            rho = 1.0 / (r * w * w)
            raw.add(c, e1, e2, u, r, w, length,
                    min(_feed(mv, lim, warned, out, program.name), _curve_speed(rho, lim)),
                    mv.line)
    n = len(raw)
    stop = [True] * n  # stop at the end of move i
    blend: list[tuple[float, float] | None] = [None] * n  # (radius, tangent distance) at end i
    cos_stop = math.cos(math.radians(lim.stop_turn_deg))
    for i in range(n - 1):
        a, b = moves[i], moves[i + 1]
        if a.exact_stop or a.kind == "dwell" or b.kind == "dwell":
            continue
        d1 = _direction_at(raw, i, True)
        d2 = _direction_at(raw, i + 1, False)
        cos_t = float(np.clip(d1 @ d2, -1.0, 1.0))
        turn = math.acos(cos_t)
        lines = a.kind in ("rapid", "line") and b.kind in ("rapid", "line")
        if turn <= COLLINEAR_RAD or (not lines and turn <= TANGENT_RAD):
            stop[i] = False
            continue
        if not lines or cos_t < cos_stop:
            continue
        half = 0.5 * turn
        d_max = 0.5 * min(raw.length[i], raw.length[i + 1])
        r = d_max / math.tan(half)
        if a.tolerance_m > 0.0:
            r = min(r, a.tolerance_m * math.cos(half) / (1.0 - math.cos(half)))
        blend[i] = (r, r * math.tan(half))
        stop[i] = False
    for i in range(n):
        if raw.dwell_s[i] > 0.0 or raw.length[i] == 0.0:
            # a dwell keeps the direction it arrived with (the setpoint's tangent stays defined)
            tangent = _direction_at(out, len(out) - 1, True) if len(out) else np.eye(3)[0]
            out.add(raw.c[i], _ZERO, _ZERO, tangent, 0.0, 0.0, 0.0, 0.0, raw.line[i],
                    raw.dwell_s[i])
            out.stop_after[-1] = True
            continue
        prev, here = (blend[i - 1] if i > 0 else None), blend[i]
        if raw.radius[i] == 0.0:
            d_in = prev[1] if prev else 0.0
            d_out = here[1] if here else 0.0
            keep = raw.length[i] - d_in - d_out
            if keep > 0.0:
                out.add(raw.c[i] + d_in * raw.u[i], _ZERO, _ZERO, raw.u[i], 0.0, 0.0, keep,
                        raw.vmax[i], raw.line[i])
        else:
            out.add(raw.c[i], raw.e1[i], raw.e2[i], raw.u[i], raw.radius[i], raw.omega[i],
                    raw.length[i], raw.vmax[i], raw.line[i])
        if here:
            r, d = here
            u1, u2 = raw.u[i], raw.u[i + 1]
            corner = raw.c[i + 1]
            q1 = corner - d * u1
            inward = (u2 - u1) / np.linalg.norm(u2 - u1)
            center = corner + inward * (r / math.cos(0.5 * math.acos(float(np.clip(
                u1 @ u2, -1.0, 1.0)))))
            e1 = (q1 - center) / r
            normal = np.cross(u1, u2)
            normal /= np.linalg.norm(normal)
            turn = math.acos(float(np.clip(u1 @ u2, -1.0, 1.0)))
            vmax = min(raw.vmax[i], raw.vmax[i + 1], _curve_speed(r, lim))
            out.add(center, e1, np.cross(normal, e1), _ZERO, r, 1.0 / r, r * turn, vmax,
                    raw.line[i + 1])
        out.stop_after[-1] = stop[i] if i < n else True
    if len(out):
        out.stop_after[-1] = True
    return out
