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
    feed_scale: float = 1.0  # feed override (LinuxCNC's, as a factor): F x scale, then clipped

    def __post_init__(self) -> None:
        for name in ("feed", "rapid", "acceleration", "jerk", "stop_turn_deg", "feed_scale"):
            v = float(getattr(self, name))
            if not math.isfinite(v) or v <= 0.0:
                raise ValueError(f"planner: {name} must be finite and > 0, got {v!r}")


@dataclass
class Pieces:
    """Column arrays, one row per piece (see the module docstring for the helix form):
    c, e1, e2, u (n, 3); radius [m], omega [rad/m], length [m], vmax [m/s], dwell_s [s],
    stop_after (bool), line (program line) (n,); warnings: the planner's, one line each."""

    c: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    u: np.ndarray
    radius: np.ndarray
    omega: np.ndarray
    length: np.ndarray
    vmax: np.ndarray
    stop_after: np.ndarray
    dwell_s: np.ndarray
    line: np.ndarray
    warnings: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.length)

    def take(self, order: np.ndarray) -> Pieces:
        cols = {f: getattr(self, f)[order] for f in _COLUMNS}
        return Pieces(**cols, warnings=self.warnings)


_COLUMNS = ("c", "e1", "e2", "u", "radius", "omega", "length", "vmax", "stop_after", "dwell_s",
            "line")


def _curve_speed(rho: np.ndarray, lim: MotionLimits) -> np.ndarray:
    """Speed limit [m/s] on curves of radius of curvature rho [m]: v^2/rho <= a, v^3/rho^2 <= j."""
    return np.minimum(np.sqrt(lim.acceleration * rho), np.cbrt(lim.jerk * rho * rho))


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


def _rows(n: int) -> dict[str, np.ndarray]:
    z3 = np.zeros((n, 3))
    return {"c": z3.copy(), "e1": z3.copy(), "e2": z3.copy(), "u": z3.copy(),
            "radius": np.zeros(n), "omega": np.zeros(n), "length": np.zeros(n),
            "vmax": np.zeros(n), "stop_after": np.zeros(n, bool), "dwell_s": np.zeros(n),
            "line": np.zeros(n, int)}


def _raw_pieces(program: Program, lim: MotionLimits) -> tuple[dict[str, np.ndarray], list[str]]:
    """One piece per move, before corners are blended (lines vectorised, arcs one by one)."""
    moves = program.moves
    n = len(moves)
    raw = _rows(n)
    kind = np.array([m.kind for m in moves])
    start = np.array([m.start for m in moves]).reshape(n, 3)
    end = np.array([m.end for m in moves]).reshape(n, 3)
    feed = np.array([m.feed_m_s for m in moves]) * lim.feed_scale
    raw["line"] = np.array([m.line for m in moves], dtype=int)
    raw["dwell_s"] = np.array([m.dwell_s for m in moves])
    raw["c"] = start.copy()
    straight = (kind == "line") | (kind == "rapid")
    d = end - start
    length = np.linalg.norm(d, axis=1)
    raw["length"] = np.where(straight, length, 0.0)
    raw["u"][straight] = d[straight] / length[straight, None]
    warnings = []
    too_fast = (kind != "rapid") & (kind != "dwell") & (feed > lim.feed * (1.0 + 1e-12))
    for i in np.flatnonzero(too_fast):
        warnings.append(f"{program.name}:{moves[i].line}: F {feed[i] * 6e4:g} mm/min is above "
                        f"the feed limit {lim.feed * 6e4:g} mm/min: clipped")
    vmax = np.where(kind == "rapid", lim.rapid, np.minimum(np.nan_to_num(feed), lim.feed))
    for i in np.flatnonzero(kind == "arc"):
        c, e1, e2, u, r, w, arc_len = _arc_form(moves[i])
        raw["c"][i], raw["e1"][i], raw["e2"][i], raw["u"][i] = c, e1, e2, u
        raw["radius"][i], raw["omega"][i], raw["length"][i] = r, w, arc_len
        vmax[i] = min(vmax[i], float(_curve_speed(np.array(1.0 / (r * w * w)), lim)))
    raw["vmax"] = np.where(kind == "dwell", 0.0, vmax)
    return raw, warnings


def _directions(raw: dict[str, np.ndarray], at_end: bool) -> np.ndarray:
    s = raw["length"] if at_end else np.zeros(len(raw["length"]))
    r, w = raw["radius"][:, None], raw["omega"][:, None]
    th = w * s[:, None]
    return r * w * (-np.sin(th) * raw["e1"] + np.cos(th) * raw["e2"]) + raw["u"]


def build_pieces(program: Program, lim: MotionLimits) -> Pieces:
    """The program's moves as pieces with blends, speed limits and stops."""
    moves = program.moves
    raw, warnings = _raw_pieces(program, lim)
    n = len(moves)
    kind = np.array([m.kind for m in moves])
    straight = (kind == "line") | (kind == "rapid")
    dwell = kind == "dwell"
    # corners between move i and i + 1
    d1, d2 = _directions(raw, True)[:-1], _directions(raw, False)[1:]
    cos_t = np.clip(np.einsum("ij,ij->i", d1, d2), -1.0, 1.0)
    turn = np.arccos(cos_t)
    lines = straight[:-1] & straight[1:]
    exact = np.array([m.exact_stop for m in moves[:-1]], dtype=bool) | dwell[:-1] | dwell[1:]
    passing = ~exact & ((turn <= COLLINEAR_RAD) | (~lines & (turn <= TANGENT_RAD)))
    blended = ~exact & ~passing & lines & (cos_t >= math.cos(math.radians(lim.stop_turn_deg)))
    half = 0.5 * turn
    with np.errstate(divide="ignore", invalid="ignore"):
        r = 0.5 * np.minimum(raw["length"][:-1], raw["length"][1:]) / np.tan(half)
        tol = np.array([m.tolerance_m for m in moves[:-1]])
        # deviation of the blend's middle from the corner: R (1/cos(h) - 1) <= P, with
        # 1 - cos(h) written 2 sin^2(h/2) (exact for tiny turns)
        r_tol = tol * np.cos(half) / (2.0 * np.sin(0.5 * half) ** 2)
        r = np.where(tol > 0.0, np.minimum(r, r_tol), r)
    r = np.where(blended, r, 0.0)
    dist = r * np.tan(half)  # where each blend leaves and joins its lines
    stop = np.ones(n, bool)
    stop[:-1] = ~(passing | blended)
    # main pieces: lines trimmed by their blends
    d_in = np.concatenate([[0.0], dist])
    d_out = np.concatenate([dist, [0.0]])
    main = _rows(n)
    for key in _COLUMNS:
        main[key] = raw[key].copy()
    main["c"] = np.where(straight[:, None], raw["c"] + d_in[:, None] * raw["u"], raw["c"])
    main["length"] = np.where(straight, raw["length"] - d_in - d_out, raw["length"])
    main["stop_after"] = stop & np.concatenate([~blended, [True]])
    keep = ~straight | (main["length"] > 0.0)
    # dwell pieces keep the direction they arrived with (the tangent stays defined)
    arrive = np.concatenate([[np.eye(3)[0]], _directions(raw, True)[:-1]])
    for i in np.flatnonzero(dwell):
        main["u"][i] = main["u"][i - 1] if i > 0 and dwell[i - 1] else arrive[i]
    main["stop_after"][dwell] = True
    # blend pieces
    b = np.flatnonzero(blended)
    blend = _rows(len(b))
    u1, u2 = raw["u"][b], raw["u"][b + 1]
    corner = raw["c"][b + 1]
    rb = r[b]
    inward = (u2 - u1) / np.linalg.norm(u2 - u1, axis=1)[:, None]
    center = corner + inward * (rb / np.cos(half[b]))[:, None]
    e1 = (corner - dist[b][:, None] * u1 - center) / rb[:, None]
    normal = np.cross(u1, u2)
    normal /= np.linalg.norm(normal, axis=1)[:, None]
    blend["c"], blend["e1"], blend["e2"] = center, e1, np.cross(normal, e1)
    blend["radius"], blend["omega"], blend["length"] = rb, 1.0 / rb, rb * turn[b]
    blend["vmax"] = np.minimum(np.minimum(raw["vmax"][b], raw["vmax"][b + 1]),
                               _curve_speed(rb, lim))
    blend["line"] = raw["line"][b + 1]
    # interleave: move i's piece, then the blend at its end
    keys = np.concatenate([2 * np.flatnonzero(keep), 2 * b + 1])
    cols = {k: np.concatenate([main[k][keep], blend[k]]) for k in _COLUMNS}
    order = np.argsort(keys, kind="stable")
    out = Pieces(**cols, warnings=warnings).take(order)
    if len(out):
        out.stop_after[-1] = True
    return out
