"""What a microscope would measure on the part a program cut (the source's chapter 4).

From a run of a G-code program (the bag's setpoints, and the tool position: the simulator's
ground truth when the bag has it, else the encoders):

- a circle (the program's full-circle arc): the least-squares fitted diameter, its error in
  percent of the programmed diameter, roundness (max minus min radial deviation from the
  fitted centre); with a tool diameter, the groove's inner and outer edge diameters (circles
  fitted to the nearest and furthest reach of the swept tool discs, every 0.5 deg);
- a square (four lines closing a square): each side's length between the corners of lines
  fitted (total least squares) to the tool positions of its middle 80 %, the largest side
  error in percent, and the largest deviation near a corner (within 10 % of the side from
  it) from the planned, blended path;
- every program: the oscillation, the largest peak above 1 Hz of the contour-error spectrum
  (Hann window, amplitude of a sinusoid, its two components across the path combined, in a
  frame that turns with the path: the largest local maximum of the amplitude spectrum) while
  the setpoint moves.

Keys of `part` (JSON, all present, null where they do not apply): kind, diameter_um,
diameter_error_percent, roundness_um, side_lengths_um, side_error_percent, corner_error_um,
oscillation_hz, oscillation_um, inner_edge_diameter_um, outer_edge_diameter_um (with a tool
diameter); also programmed_diameter_um or programmed_side_um.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mill_bag.bagio import RunData
from mill_trajectory.gcode import Move, Program

__all__ = ["part_metrics", "fit_circle", "fit_line", "oscillation", "path_frame_errors",
           "PART_KEYS"]

# The keys of `part` (the contract), present in every result: None where they do
# not apply (a circle has no sides, a square no diameter, no tool diameter no edges).
PART_KEYS = ("kind", "diameter_um", "diameter_error_percent", "roundness_um", "side_lengths_um",
             "side_error_percent", "corner_error_um", "oscillation_hz", "oscillation_um",
             "inner_edge_diameter_um", "outer_edge_diameter_um")

UM = 1e6
_ON_PATH_M = 1e-9  # a setpoint this close to a programmed move is on it
_EDGE_BIN_RAD = math.radians(0.5)
_CORNER_ZONE = 0.1  # of the side length, around each corner
_SIDE_MIDDLE = 0.1  # the middle 80 %: from 10 % to 90 % of each side
_MIN_OSC_HZ = 1.0


def fit_circle(uv: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares circle (centre, radius) of 2-D points: the algebraic (Kasa) fit, then
    Gauss-Newton on the geometric distances."""
    u, v = uv[:, 0], uv[:, 1]
    a = np.column_stack([u, v, np.ones(len(u))])
    sol, *_ = np.linalg.lstsq(a, u * u + v * v, rcond=None)
    c = np.array([sol[0] / 2, sol[1] / 2])
    r = math.sqrt(sol[2] + c @ c)
    for _ in range(20):
        d = uv - c
        rho = np.linalg.norm(d, axis=1)
        jac = np.column_stack([-d[:, 0] / rho, -d[:, 1] / rho, -np.ones(len(rho))])
        step, *_ = np.linalg.lstsq(jac, -(rho - r), rcond=None)
        c, r = c + step[:2], r + step[2]
        if np.max(np.abs(step)) < 1e-15:
            break
    return c, float(r)


def fit_line(uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Total-least-squares line of 2-D points: (a point on it, unit direction)."""
    m = uv.mean(axis=0)
    _, _, vt = np.linalg.svd(uv - m, full_matrices=False)
    return m, vt[0]


def _intersect(p1: np.ndarray, d1: np.ndarray, p2: np.ndarray, d2: np.ndarray) -> np.ndarray:
    t = np.linalg.solve(np.column_stack([d1, -d2]), p2 - p1)
    return p1 + t[0] * d1


def oscillation(contour: np.ndarray, rate_hz: float) -> tuple[float, float]:
    """(frequency [Hz], amplitude [m]) of the largest spectral peak above 1 Hz of a (N, 3)
    error series: Hann-windowed, mean removed, amplitudes of the components combined."""
    x = contour[np.all(np.isfinite(contour), axis=1)]
    if len(x) < 16:
        return math.nan, math.nan
    w = np.hanning(len(x))
    spec = np.fft.rfft((x - x.mean(axis=0)) * w[:, None], axis=0)
    amp = 2.0 * np.sqrt(np.sum(np.abs(spec) ** 2, axis=1)) / w.sum()
    f = np.fft.rfftfreq(len(x), 1.0 / rate_hz)
    # a peak: a local maximum (the leakage of slower content above 1 Hz falls monotonically)
    peak = np.zeros(len(f), bool)
    peak[1:-1] = (amp[1:-1] > amp[:-2]) & (amp[1:-1] >= amp[2:])
    candidates = peak & (f > _MIN_OSC_HZ)
    if not np.any(candidates):
        return math.nan, 0.0
    i = int(np.argmax(np.where(candidates, amp, -1.0)))
    return float(f[i]), float(amp[i])


def path_frame_errors(contour: np.ndarray, tangent: np.ndarray, setpoint: np.ndarray
                      ) -> np.ndarray:
    """The contour error vectors (N, 3) in a frame that turns with the path: components along
    n1 = a x t and n2 = t x n1 (t the tangent, a the axis the setpoint moves least along: the
    spindle axis of a planar cut), so an oscillation across a curved path stays one spectral
    line; rows where t is along a are zero."""
    span = np.nanmax(setpoint, axis=0) - np.nanmin(setpoint, axis=0)
    a = np.eye(3)[int(np.argmin(span))]
    n1 = np.cross(a, tangent)
    norm = np.linalg.norm(n1, axis=1)
    ok = norm > 1e-6
    n1[ok] /= norm[ok, None]
    n1[~ok] = 0.0
    n2 = np.cross(tangent, n1)
    out = np.zeros_like(contour)
    out[:, 0] = np.einsum("ij,ij->i", contour, n1)
    out[:, 1] = np.einsum("ij,ij->i", contour, n2)
    return out


def _plane_basis(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    e1 = np.cross(normal, np.eye(3)[int(np.argmin(np.abs(normal)))])
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(normal, e1)


def _is_full_circle(m: Move) -> bool:
    return m.kind == "arc" and abs(abs(m.sweep_rad) - 2 * math.pi) < 1e-9 and \
        float(np.linalg.norm(m.end - m.start)) < _ON_PATH_M


def _square(moves: list[Move]) -> list[Move] | None:
    """Four consecutive feed lines closing a square (equal sides, right angles), if any."""
    for i in range(len(moves) - 3):
        quad = moves[i:i + 4]
        if any(m.kind != "line" for m in quad):
            continue
        d = [m.end - m.start for m in quad]
        lengths = [float(np.linalg.norm(x)) for x in d]
        closed = float(np.linalg.norm(quad[-1].end - quad[0].start)) < _ON_PATH_M
        square = max(lengths) - min(lengths) < 1e-9 and all(
            abs(float(d[j] @ d[(j + 1) % 4])) < 1e-12 for j in range(4))
        if closed and square:
            return quad
    return None


def _circle_metrics(m: Move, sp: np.ndarray, tool_pos: np.ndarray,
                    tool_d: float | None) -> dict[str, Any]:
    assert m.center is not None and m.normal is not None
    r_prog = float(np.linalg.norm(m.start - m.center))
    e1, e2 = _plane_basis(m.normal)
    rel_sp = sp - m.center
    on = (np.abs(np.linalg.norm(rel_sp - np.outer(rel_sp @ m.normal, m.normal), axis=1)
                 - r_prog) < _ON_PATH_M) & (np.abs(rel_sp @ m.normal) < _ON_PATH_M)
    rel = tool_pos[on] - m.center
    uv = np.column_stack([rel @ e1, rel @ e2])
    c, r = fit_circle(uv)
    rho = np.linalg.norm(uv - c, axis=1)
    out: dict[str, Any] = {
        "kind": "circle", "programmed_diameter_um": 2 * r_prog * UM, "diameter_um": 2 * r * UM,
        "diameter_error_percent": 100.0 * (r - r_prog) / r_prog,
        "roundness_um": float(rho.max() - rho.min()) * UM}
    if tool_d:
        inner, outer = _groove_edges(uv - c, 0.5 * tool_d)
        out["inner_edge_diameter_um"] = 2 * fit_circle(inner)[1] * UM
        out["outer_edge_diameter_um"] = 2 * fit_circle(outer)[1] * UM
    return out


def _groove_edges(uv: np.ndarray, tool_r: float) -> tuple[np.ndarray, np.ndarray]:
    """Points of the inner and outer edges of the groove that a tool of radius `tool_r`
    sweeps along the centre positions uv (about the origin), every 0.5 deg: along each
    direction the nearest and furthest reach of the tool discs that cross it."""
    ang = np.arctan2(uv[:, 1], uv[:, 0])
    order = np.argsort(ang)
    ang, uv = ang[order], uv[order]
    rho = np.linalg.norm(uv, axis=1)
    half = math.asin(min(1.0, tool_r / max(float(rho.min()), tool_r)))
    inner, outer = [], []
    for th in np.arange(-math.pi, math.pi, _EDGE_BIN_RAD):
        lo, hi = np.searchsorted(ang, [th - half, th + half])
        sel = np.r_[lo:hi]
        if th - half < -math.pi:  # the window wraps around +-pi
            sel = np.r_[sel, np.searchsorted(ang, th - half + 2 * math.pi):len(ang)]
        if th + half > math.pi:
            sel = np.r_[sel, 0:np.searchsorted(ang, th + half - 2 * math.pi)]
        if sel.size == 0:
            continue
        u = np.array([math.cos(th), math.sin(th)])
        along = uv[sel] @ u
        across = uv[sel] @ np.array([-u[1], u[0]])
        ok = np.abs(across) <= tool_r
        if not np.any(ok):
            continue
        reach = np.sqrt(tool_r**2 - across[ok] ** 2)
        inner.append(u * float(np.min(along[ok] - reach)))
        outer.append(u * float(np.max(along[ok] + reach)))
    return np.array(inner), np.array(outer)


def _square_metrics(quad: list[Move], sp: np.ndarray, tool_pos: np.ndarray) -> dict[str, Any]:
    side = float(np.linalg.norm(quad[0].end - quad[0].start))
    origin = quad[0].start
    n = np.cross(quad[0].end - quad[0].start, quad[1].end - quad[1].start)
    n /= np.linalg.norm(n)
    e1 = (quad[0].end - quad[0].start) / side
    e2 = np.cross(n, e1)

    def uv(p: np.ndarray) -> np.ndarray:
        q = p - origin
        return np.column_stack([q @ e1, q @ e2])

    sp_uv, tool_uv = uv(sp), uv(tool_pos)
    in_plane = np.abs((sp - origin) @ n) < _ON_PATH_M
    lines, corner_err = [], 0.0
    for m in quad:
        a, b = uv(m.start[None])[0], uv(m.end[None])[0]
        d = (b - a) / side
        along = (sp_uv - a) @ d
        across = np.abs((sp_uv - a) @ np.array([-d[1], d[0]]))
        middle = in_plane & (across < _ON_PATH_M) & (along > _SIDE_MIDDLE * side) & \
            (along < (1 - _SIDE_MIDDLE) * side)
        lines.append(fit_line(tool_uv[middle]))
        # near the corner at this side's end: deviation from the planned (blended) path
        near = in_plane & (np.linalg.norm(sp_uv - b, axis=1) < _CORNER_ZONE * side)
        if np.any(near):
            from scipy.spatial import cKDTree

            dist, _ = cKDTree(sp_uv[near]).query(tool_uv[near])
            corner_err = max(corner_err, float(dist.max()))
    corners = [_intersect(*lines[i - 1], *lines[i]) for i in range(4)]
    lengths = [float(np.linalg.norm(corners[(i + 1) % 4] - corners[i])) for i in range(4)]
    errors = [(x - side) / side for x in lengths]
    worst = max(errors, key=abs)
    return {"kind": "square", "programmed_side_um": side * UM,
            "side_lengths_um": [x * UM for x in lengths],
            "side_error_percent": 100.0 * worst, "corner_error_um": corner_err * UM}


def part_metrics(run: RunData, program: Program, rate_hz: float,
                 tool_diameter_m: float | None = None) -> dict[str, Any]:
    """The `part` section of a run of `program` (see the module docstring); lengths in um."""
    sp = run.setpoint
    tool = run.true_position if run.true_position is not None else run.measured
    ok = np.all(np.isfinite(sp), axis=1) & np.all(np.isfinite(tool), axis=1)
    sp, tool = sp[ok], tool[ok]
    feed_moves = [m for m in program.moves if m.kind in ("line", "arc")]
    circle = next((m for m in feed_moves if _is_full_circle(m)), None)
    quad = _square(feed_moves)
    out: dict[str, Any] = dict.fromkeys(PART_KEYS)  # every key, None where it does not apply
    out["kind"] = "program"
    if circle is not None:
        out.update(_circle_metrics(circle, sp, tool, tool_diameter_m))
    elif quad is not None:
        out.update(_square_metrics(quad, sp, tool))
    moving = np.linalg.norm(run.setpoint_velocity, axis=1) > 0.0
    f, a = oscillation(path_frame_errors(run.contour, run.tangent, run.setpoint)[moving],
                       rate_hz)
    out["oscillation_hz"] = f
    out["oscillation_um"] = a * UM
    return out
