"""Curves (path primitives) parametrised by arc length s [m]; positions in metres.

`Curve` is the base class (not `Path`: that name belongs to pathlib); `Square` is a
`Polyline` closed over its four corners.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

_PERP_TOL = 1e-9  # relative tolerance for "start - center is perpendicular to normal"


def _vec3(value: Any, name: str) -> np.ndarray:
    """Convert to a finite float (3,) array or raise ValueError."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a 3-vector of numbers, got {value!r}") from None
    if arr.shape != (3,):
        raise ValueError(f"{name} must be a 3-vector, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return arr.copy()


def _dot(w: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Row-wise w . v of (N, 3) rows, written out: each row's bits do not depend on N (a
    matrix product's kernel may sum differently for other sizes)."""
    return w[:, 0] * v[0] + w[:, 1] * v[1] + w[:, 2] * v[2]


def line_distance(q: np.ndarray, a: np.ndarray, u: np.ndarray,
                  length: float | np.ndarray) -> np.ndarray:
    """Distance [m] of points q to lines from a along the unit u for length, broadcast
    (..., 3) -> (...). Written out per coordinate: the same bits for a (point, line) pair
    whatever else is measured with it (a run's figures do not depend on its chunks)."""
    w0, w1, w2 = q[..., 0] - a[..., 0], q[..., 1] - a[..., 1], q[..., 2] - a[..., 2]
    along = np.clip(w0 * u[..., 0] + w1 * u[..., 1] + w2 * u[..., 2], 0.0, length)
    g0, g1, g2 = w0 - along * u[..., 0], w1 - along * u[..., 1], w2 - along * u[..., 2]
    return np.sqrt(g0 * g0 + g1 * g1 + g2 * g2)


def _points(points: np.ndarray) -> np.ndarray:
    q = np.asarray(points, dtype=float)
    if q.ndim == 1:
        q = q.reshape(1, 3)
    if q.ndim != 2 or q.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {q.shape}")
    return q


class Curve(ABC):
    """A geometric curve p(s), s in [0, length] [m]."""

    length: float

    @abstractmethod
    def evaluate(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return (p [m], dp/ds [unit], d2p/ds2 [1/m]), each (N, 3), at s [m] clamped."""

    @abstractmethod
    def distance(self, points: np.ndarray) -> np.ndarray:
        """Return the exact Euclidean distance [m] of each (N, 3) point to the curve."""

    def segments(self) -> list[Curve]:
        """Pieces traversed with an exact stop between them (a primitive returns [self])."""
        return [self]

    def _s(self, s: np.ndarray) -> np.ndarray:
        return np.clip(np.asarray(s, dtype=float).reshape(-1), 0.0, self.length)


class Line(Curve):
    """Straight segment from ``start`` to ``end`` [m]."""

    def __init__(self, start: ArrayLike, end: ArrayLike) -> None:
        self.start = _vec3(start, "line: start")
        self.end = _vec3(end, "line: end")
        with np.errstate(over="ignore", invalid="ignore"):  # refused below if not finite
            delta = self.end - self.start
            self.length = float(np.linalg.norm(delta))
        if not self.length > 0.0:
            raise ValueError("line: start and end must differ (zero-length line)")
        if not math.isfinite(self.length):
            raise ValueError("line: its length is beyond a double")
        self.direction = delta / self.length

    def evaluate(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s = self._s(s)
        frac = (s / self.length)[:, None]
        p = self.start + frac * (self.end - self.start)
        p[s >= self.length] = self.end
        dp = np.broadcast_to(self.direction, p.shape).copy()
        return p, dp, np.zeros_like(p)

    def distance(self, points: np.ndarray) -> np.ndarray:
        return line_distance(_points(points), self.start, self.direction, self.length)

    def __repr__(self) -> str:
        return f"Line(start={self.start.tolist()}, end={self.end.tolist()})"


class Arc(Curve):
    """Circular arc from ``start`` around ``center`` in the plane with normal ``normal``.

    Positive ``sweep_deg`` turns counter-clockwise by the right-hand rule about ``normal``;
    0 < |sweep_deg| <= 360. With e1 = (start - center)/R and e2 = n x e1:
    p(s) = center + R (cos(theta) e1 + sin(theta) e2), theta = sign(sweep) s / R.
    """

    def __init__(
        self,
        center: ArrayLike,
        start: ArrayLike,
        normal: ArrayLike,
        sweep_deg: float,
    ) -> None:
        self.center = _vec3(center, "arc: center")
        self.start = _vec3(start, "arc: start")
        n = _vec3(normal, "arc: normal")
        sweep_deg = float(sweep_deg)
        n_norm = float(np.linalg.norm(n))
        if not n_norm > 0.0:
            raise ValueError("arc: normal must be non-zero")
        if not math.isfinite(sweep_deg) or sweep_deg == 0.0 or abs(sweep_deg) > 360.0:
            raise ValueError(f"arc: sweep_deg must be non-zero, |sweep| <= 360, got {sweep_deg}")
        with np.errstate(over="ignore", invalid="ignore"):  # refused below if not finite
            radial = self.start - self.center
            self.radius = float(np.linalg.norm(radial))
        if not self.radius > 0.0:
            raise ValueError("arc: start must differ from center (zero radius)")
        if not math.isfinite(self.radius * 2.0 * math.pi):
            raise ValueError("arc: its radius is beyond a double")
        self.normal = n / n_norm
        e1 = radial / self.radius
        if abs(float(e1 @ self.normal)) > _PERP_TOL:
            raise ValueError("arc: start - center must be perpendicular to normal")
        e1 = e1 - (e1 @ self.normal) * self.normal
        self.e1 = e1 / np.linalg.norm(e1)
        self.e2 = np.cross(self.normal, self.e1)
        self.sweep_deg = sweep_deg
        self.sweep = math.radians(sweep_deg)
        self.sign = 1.0 if sweep_deg > 0 else -1.0
        self.length = self.radius * abs(self.sweep)
        if abs(sweep_deg) == 360.0:
            self.end = self.start.copy()
        else:
            radial_end = math.cos(self.sweep) * self.e1 + math.sin(self.sweep) * self.e2
            self.end = self.center + self.radius * radial_end

    def evaluate(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s = self._s(s)
        theta = self.sign * s / self.radius
        c, sn = np.cos(theta)[:, None], np.sin(theta)[:, None]
        radial = c * self.e1 + sn * self.e2
        p = self.center + self.radius * radial
        p[s <= 0.0] = self.start
        p[s >= self.length] = self.end
        dp = self.sign * (-sn * self.e1 + c * self.e2)
        ddp = -radial / self.radius
        return p, dp, ddp

    def distance(self, points: np.ndarray) -> np.ndarray:
        w = _points(points) - self.center
        h = _dot(w, self.normal)
        x, y = _dot(w, self.e1), _dot(w, self.e2)
        rho = np.hypot(x, y)
        phi = np.mod(self.sign * np.arctan2(y, x), 2.0 * math.pi)
        on_span = (phi <= abs(self.sweep)) | (abs(self.sweep_deg) >= 360.0)
        d_circle = np.hypot(h, rho - self.radius)
        d_ends = np.minimum(
            np.linalg.norm(w + self.center - self.start, axis=1),
            np.linalg.norm(w + self.center - self.end, axis=1),
        )
        return np.where(on_span, d_circle, d_ends)

    def __repr__(self) -> str:
        return (
            f"Arc(center={self.center.tolist()}, start={self.start.tolist()}, "
            f"normal={self.normal.tolist()}, sweep_deg={self.sweep_deg})"
        )


def _rotation(axis: str, angle_rad: float) -> np.ndarray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    if axis == "x":
        return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    if axis == "y":
        return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    raise ValueError(f"inclined_circle: axis must be 'x' or 'y', got {axis!r}")


class InclinedCircle(Arc):
    """Full circle of ``diameter`` [m] that starts and ends at ``start``, tilted about an axis.

    Untilted (in the XY plane): centre c = start + (R, 0, 0) and
    p(theta) = c + R (-cos(theta), -sin(theta), 0), theta in [0, 2 pi], i.e. counter-clockwise
    seen from +Z, starting at ``start`` and initially moving in -Y. The whole circle is then
    rotated by ``inclination_deg`` (right-hand rule) about the line through ``start`` parallel
    to ``axis`` ('x' or 'y').
    """

    def __init__(
        self,
        diameter: float,
        inclination_deg: float,
        axis: str = "x",
        start: ArrayLike = (0.0, 0.0, 0.0),
    ) -> None:
        diameter = float(diameter)
        inclination_deg = float(inclination_deg)
        if not math.isfinite(diameter) or diameter <= 0.0:
            raise ValueError(f"inclined_circle: diameter must be finite and > 0, got {diameter}")
        if not math.isfinite(inclination_deg):
            raise ValueError("inclined_circle: inclination_deg must be finite")
        rot = _rotation(axis, math.radians(inclination_deg))
        start_v = _vec3(start, "inclined_circle: start")
        self.diameter = diameter
        self.inclination_deg = inclination_deg
        self.axis = axis
        center = start_v + rot @ np.array([0.5 * diameter, 0.0, 0.0])
        super().__init__(center, start_v, rot @ np.array([0.0, 0.0, 1.0]), 360.0)

    def __repr__(self) -> str:
        return (
            f"InclinedCircle(diameter={self.diameter}, inclination_deg={self.inclination_deg}, "
            f"axis={self.axis!r}, start={self.start.tolist()})"
        )


class Polyline(Curve):
    """Straight segments between consecutive points [m], exact stop at every corner."""

    def __init__(self, points: ArrayLike) -> None:
        pts = np.asarray(points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 2:
            raise ValueError(f"polyline: points must have shape (N>=2, 3), got {pts.shape}")
        if not np.all(np.isfinite(pts)):
            raise ValueError("polyline: points must be finite")
        self.points = pts.copy()
        self.lines: list[Line] = []
        for i in range(len(pts) - 1):
            if np.array_equal(pts[i], pts[i + 1]):
                raise ValueError(f"polyline: zero-length segment between points {i} and {i + 1}")
            self.lines.append(Line(pts[i], pts[i + 1]))
        self._starts = np.concatenate([[0.0], np.cumsum([ln.length for ln in self.lines])])
        self.length = float(self._starts[-1])
        if not math.isfinite(self.length):
            raise ValueError("polyline: its length is beyond a double")
        self._nearest: Any = None  # nearest.PartSet of the segments, made at the first query

    def evaluate(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """At a corner exactly, the tangent is that of the segment about to be traversed."""
        return evaluate_joined(list(self.lines), self._starts, self._s(s))

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Distance to the nearest segment (`nearest.PartSet`: memory and time follow the
        points and the segments, not their product)."""
        from .nearest import PartSet

        if self._nearest is None:
            self._nearest = PartSet(self.lines)
        return self._nearest.distance(_points(points))

    def segments(self) -> list[Curve]:
        return list(self.lines)

    def __repr__(self) -> str:
        return f"Polyline(points={self.points.tolist()})"


def evaluate_joined(parts: list[Curve], starts: np.ndarray, s: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(p, dp/ds, d2p/ds2) of curves joined end to end, part i from arc length starts[i]
    [m]; at a joint exactly, the part about to be traversed."""
    idx = np.clip(np.searchsorted(starts, s, side="right") - 1, 0, len(parts) - 1)
    out = [np.empty((s.size, 3)) for _ in range(3)]
    order = np.argsort(idx, kind="stable")  # the samples of each part together: one pass
    sorted_idx = idx[order]
    bounds = np.flatnonzero(np.diff(sorted_idx)) + 1
    for run in np.split(order, bounds):
        if run.size:
            i = int(idx[run[0]])
            for o, v in zip(out, parts[i].evaluate(s[run] - starts[i])):
                o[run] = v
    return out[0], out[1], out[2]


_PLANES = {"xy": (0, 1), "yz": (1, 2), "xz": (0, 2)}


class Square(Polyline):
    """Closed square of ``side`` [m]: start -> +u -> +u+v -> +v -> start, exact stop at every
    corner.

    ``plane`` is 'xy', 'yz' or 'xz' (u is the first axis letter, v the second).
    """

    def __init__(self, side: float, start: ArrayLike = (0.0, 0.0, 0.0),
                 plane: str = "xy") -> None:
        side = float(side)
        if not math.isfinite(side) or side <= 0.0:
            raise ValueError(f"square: side must be finite and > 0, got {side}")
        if plane not in _PLANES:
            raise ValueError(f"square: plane must be one of {sorted(_PLANES)}, got {plane!r}")
        p0 = _vec3(start, "square: start")
        iu, iv = _PLANES[plane]
        u, v = np.zeros(3), np.zeros(3)
        u[iu], v[iv] = side, side
        super().__init__([p0, p0 + u, p0 + u + v, p0 + v, p0])
        self.side, self.plane = side, plane

    def __repr__(self) -> str:
        return f"Square(side={self.side}, start={self.points[0].tolist()}, plane={self.plane!r})"


class Hold(Curve):
    """Stand still at `position` (m): a path of zero length, for experiments and dwell.

    Its tangent is the +X unit vector, so the setpoint's tangent stays defined.
    """

    def __init__(self, position: ArrayLike = (0.0, 0.0, 0.0)) -> None:
        self.position = _vec3(position, "hold: position")
        self.length = 0.0

    def evaluate(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n = np.asarray(s, dtype=float).size
        tangent = np.zeros((n, 3))
        tangent[:, 0] = 1.0
        return np.tile(self.position, (n, 1)), tangent, np.zeros((n, 3))

    def distance(self, points: np.ndarray) -> np.ndarray:
        return np.linalg.norm(_points(points) - self.position, axis=1)

    def __repr__(self) -> str:
        return f"Hold({self.position.tolist()})"


# type -> (required keys, optional keys with defaults, builder)
_SPECS: dict[str, tuple[tuple[str, ...], dict[str, Any], Any]] = {
    "line": (("start", "end"), {}, Line),
    "arc": (("center", "start", "normal", "sweep_deg"), {}, Arc),
    "inclined_circle": (
        ("diameter", "inclination_deg"),
        {"axis": "x", "start": (0.0, 0.0, 0.0)},
        InclinedCircle,
    ),
    "polyline": (("points",), {}, Polyline),
    "square": (("side",), {"start": (0.0, 0.0, 0.0), "plane": "xy"}, Square),
    "hold": ((), {"position": (0.0, 0.0, 0.0)}, Hold),
}


_STRING_KEYS = ("axis", "plane")
_SCALAR_KEYS = ("diameter", "inclination_deg", "sweep_deg", "side")


def _check_value(key: str, value: Any) -> None:
    if key in _STRING_KEYS:
        if not isinstance(value, str):
            raise ValueError(f"path: key '{key}' must be a string, got {value!r}")
        return
    if isinstance(value, str):
        raise ValueError(f"path: key '{key}' must be numeric, got {value!r}")
    if key in _SCALAR_KEYS and (isinstance(value, bool) or not isinstance(value, (int, float))):
        raise ValueError(f"path: key '{key}' must be a number, got {value!r}")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"path: key '{key}' must be numeric, got {value!r}") from None
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"path: key '{key}' must be finite, got {value!r}")


def path_from_spec(spec: Mapping[str, Any]) -> Curve:
    """Build a Curve from a plain dict with SI floats, e.g. {"type": "line", "start": ..., ...}."""
    # ValueError (not TypeError) on purpose throughout: callers catch one error type.
    if not isinstance(spec, Mapping):
        kind = type(spec).__name__
        raise ValueError(f"path: spec must be a mapping, got {kind}")
    if "type" not in spec:
        raise ValueError(f"path: missing key 'type' (expected one of: {', '.join(sorted(_SPECS))})")
    kind = spec["type"]
    if not isinstance(kind, str) or kind not in _SPECS:
        raise ValueError(
            f"path: unknown type {kind!r} (expected one of: {', '.join(sorted(_SPECS))})"
        )
    required, optional, builder = _SPECS[kind]
    allowed = sorted({"type", *required, *optional})
    for key in spec:
        if key not in allowed:
            raise ValueError(f"path: unknown key '{key}' (expected one of: {', '.join(allowed)})")
    for key in required:
        if key not in spec:
            raise ValueError(f"path: missing key '{key}' for type '{kind}'")
    kwargs = {**optional, **{k: v for k, v in spec.items() if k != "type"}}
    for key, value in kwargs.items():
        _check_value(key, value)
    return builder(**kwargs)
