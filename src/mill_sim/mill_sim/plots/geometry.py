"""The path's plane and the normal (contour) error of positions against the desired path.

The desired path is taken as dense samples of the geometric curve (every `SPACING_M` of
arc length); a position's foot on the path is its nearest sample moved along that sample's
tangent, so the normal error is exact to far below a nanometre for the spacing used.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Plane", "plane_of", "PathSamples", "path_samples", "polyline_samples",
           "NormalErrors", "normal_errors"]

SPACING_M = 0.5e-6  # arc length between path samples
MAX_SAMPLES = 2_000_000
_AXIS = "XYZ"


@dataclass(frozen=True)
class Plane:
    """Plane coordinates u = p . e1, v = p . e2 [m] of the path's plane (normal n)."""

    e1: np.ndarray
    e2: np.ndarray
    n: np.ndarray
    u_label: str  # "X" or "u (along X)"
    v_label: str
    fitted: bool  # the path is not planar: its best-fit plane

    def uv(self, p: np.ndarray) -> np.ndarray:
        """(N, 2) plane coordinates of (N, 3) points."""
        return np.column_stack([p @ self.e1, p @ self.e2])

    def describe(self) -> str:
        """"the path's plane Y-Z (normal (1, 0, 0))"; "best-fit plane" when not planar."""
        what = "best-fit plane" if self.fitted else "plane"
        if len(self.u_label) == 1:
            return f"the path's {what} {self.u_label}-{self.v_label} (normal {_direction(self.n)})"
        return (f"the path's {what} (u {self.u_label[3:-1]}, v {self.v_label[3:-1]}; normal "
                f"{_direction(self.n)})")


def _direction(v: np.ndarray) -> str:
    """(0, 0.707, 0.707): three decimals, whole numbers without them."""
    return "(" + ", ".join(f"{c:.0f}" if abs(c - round(c)) < 5e-4 else f"{c:.3f}"
                           for c in v + 0.0) + ")"


def plane_of(points: np.ndarray, tangents: np.ndarray | None = None) -> Plane:
    """The plane a path (N, 3) lies in; a coordinate plane (X-Y, Y-Z or X-Z) when its normal
    is a coordinate axis, else e1 the coordinate axis nearest to the plane and e2 = n x e1
    (its largest component positive). With the tangents, the samples moving within 30 deg
    of a first plane's normal (a program's plunges and retracts) are left out and the plane
    fitted again. A line or a point: the plane holding it and the coordinate axis most
    across it."""
    ok = np.all(np.isfinite(points), axis=1)
    n, fitted = _normal(points[ok])
    if tangents is not None and n is not None:
        across = np.abs(tangents[ok] @ n) < math.cos(math.radians(30.0))
        if np.count_nonzero(across) > 2:
            n, fitted = _normal(points[ok][across])
    eye = np.eye(3)
    if n is None:
        return Plane(eye[0], eye[1], eye[2], "X", "Y", False)
    k = int(np.argmax(np.abs(n)))
    if abs(n[k]) > 1 - 1e-9:  # a coordinate plane, axes in order
        i, j = [a for a in range(3) if a != k]
        return Plane(eye[i], eye[j], np.cross(eye[i], eye[j]), _AXIS[i], _AXIS[j], fitted)
    proj = eye - np.outer(n, n)
    i = int(np.argmax(np.linalg.norm(proj, axis=0)))
    e1 = proj[:, i] / np.linalg.norm(proj[:, i])
    e2 = np.cross(n, e1)
    if e2[int(np.argmax(np.abs(e2)))] < 0:
        e2, n = -e2, -n
    lab1 = f"u (along {_AXIS[i]})" if abs(e1[i]) > 1 - 1e-9 else f"u (along {_direction(e1)})"
    return Plane(e1, e2, n, lab1, f"v (along {_direction(e2)})", fitted)


def _normal(p: np.ndarray) -> tuple[np.ndarray | None, bool]:
    """(unit normal, not planar) of points (N, 3): the direction of least spread; None for
    fewer than two distinct points."""
    if len(p) < 2:
        return None, False
    _, s, vt = np.linalg.svd(p - p.mean(axis=0), full_matrices=False)
    if not s[0] > 0:
        return None, False
    if len(s) < 3 or s[1] <= 1e-9 * s[0]:  # a line: across it, with the axis most across
        d = vt[0]
        n = np.cross(d, np.eye(3)[int(np.argmin(np.abs(d)))])
        return n / np.linalg.norm(n), False
    return vt[2], bool(s[2] > 1e-6 * s[0])


@dataclass(frozen=True)
class PathSamples:
    """Dense points of the desired path (M, 3) [m] and their unit tangents (M, 3)."""

    points: np.ndarray
    tangents: np.ndarray


def path_samples(curve: object) -> PathSamples:
    """Samples of a `mill_trajectory` curve every SPACING_M (at most MAX_SAMPLES); a path of
    no length (a hold) has no tangent: its normal error is the whole offset."""
    length = float(getattr(curve, "length", 0.0))
    n = int(min(MAX_SAMPLES, max(2, math.ceil(length / SPACING_M) + 1)))
    p, dp, _ = curve.evaluate(np.linspace(0.0, length, n))  # type: ignore[attr-defined]
    return PathSamples(p, dp if length > 0 else np.zeros_like(p))


def polyline_samples(points: np.ndarray) -> PathSamples:
    """A path given only as successive points (a bag's setpoints, no scenario): the points
    and the directions between them."""
    p = points[np.all(np.isfinite(points), axis=1)]
    d = np.gradient(p, axis=0) if len(p) > 1 else np.zeros_like(p)
    norm = np.linalg.norm(d, axis=1)
    ok = norm > 0
    d[ok] /= norm[ok, None]
    return PathSamples(p, d)


@dataclass(frozen=True)
class NormalErrors:
    """Per position: its foot on the path (N, 3), the normal error vector (N, 3) [m]
    (position minus foot, across the path) and the path's unit tangent at the foot (N, 3);
    NaN rows where the position is not finite."""

    foot: np.ndarray
    error: np.ndarray
    tangent: np.ndarray

    @property
    def distance(self) -> np.ndarray:
        """|error| [m]: the distance to the path."""
        return np.linalg.norm(self.error, axis=1)

    def in_plane(self, plane: Plane) -> np.ndarray:
        """The error's component in the plane, (N, 3) [m]."""
        return self.error - np.outer(self.error @ plane.n, plane.n)

    def magnified_uv(self, plane: Plane, factor: float) -> np.ndarray:
        """(N, 2) plane coordinates of foot + factor x the in-plane error [m]."""
        return plane.uv(self.foot + factor * self.in_plane(plane))

    def path_frame(self, plane: Plane) -> np.ndarray:
        """(N, 3) [m]: the error across the path within the plane (positive to the left of
        the motion seen from +n), out of the plane (along n), and 0; where the path has no
        direction across n (a hold, a plunge along n) the in-plane error as its e1 and e2
        components in the first and third columns."""
        side = np.cross(plane.n, self.tangent)
        norm = np.linalg.norm(side, axis=1)
        ok = norm > 1e-6
        side[ok] /= norm[ok, None]
        out = np.column_stack([np.einsum("ij,ij->i", self.error, side), self.error @ plane.n,
                               np.zeros(len(self.error))])
        out[~ok, 0] = self.error[~ok] @ plane.e1
        out[~ok, 2] = self.error[~ok] @ plane.e2
        return out


def normal_errors(positions: np.ndarray, path: PathSamples) -> NormalErrors:
    """The foot on the path and the normal error of each position (N, 3)."""
    from scipy.spatial import cKDTree

    n = len(positions)
    foot = np.full((n, 3), np.nan)
    err = np.full((n, 3), np.nan)
    tan = np.full((n, 3), np.nan)
    ok = np.all(np.isfinite(positions), axis=1)
    if not np.any(ok) or not len(path.points):
        return NormalErrors(foot, err, tan)
    p = positions[ok]
    _, idx = cKDTree(path.points).query(p)
    q, t = path.points[idx], path.tangents[idx]
    along = np.einsum("ij,ij->i", p - q, t)
    f = q + along[:, None] * t
    foot[ok], err[ok], tan[ok] = f, p - f, t
    return NormalErrors(foot, err, tan)
