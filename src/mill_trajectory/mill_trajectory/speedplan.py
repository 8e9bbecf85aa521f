"""Speeds along a program's pieces: junction speeds, then one seven-phase S-curve per piece.

Junction speeds start at the lower speed limit of the two pieces (0 where the motion stops)
and are lowered by a backward and a forward pass until every piece can change between its
two junction speeds within its length (jerk-limited, acceleration 0 at the junctions, the
closed form of `scurve.reachable_speed`). Each piece then gets the time-optimal profile
between its junction speeds: jerk up, hold, jerk down to its peak speed, cruise, and the
mirror down to the end speed (the rest-to-rest seven-phase profile of `scurve` when both
ends are at rest). Units: m, s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .pieces import MotionLimits, Pieces
from .scurve import change_distance, change_phases, reachable_speed

__all__ = ["SpeedPlan", "plan_speeds", "junction_speeds", "segment_phases"]

_BISECTIONS = 60  # peak-speed bisection steps (2^-60: far below float resolution)


@dataclass(frozen=True)
class SpeedPlan:
    """Phase table of the whole program: phase k starts at time ``t[k]`` [s] on piece
    ``piece[k]`` with local state s [m], v [m/s], a [m/s^2] and holds jerk ``j`` [m/s^3];
    ``duration`` [s] is the motion time; ``v_start``, ``v_peak``, ``v_end`` per piece."""

    t: np.ndarray
    piece: np.ndarray
    s: np.ndarray
    v: np.ndarray
    a: np.ndarray
    j: np.ndarray
    duration: float
    v_start: np.ndarray
    v_peak: np.ndarray
    v_end: np.ndarray


def junction_speeds(length: np.ndarray, vmax: np.ndarray, stop_after: np.ndarray,
                    acceleration: float, jerk: float) -> np.ndarray:
    """Speeds [m/s] at the n+1 junctions of n pieces (0 at both ends and after stops)."""
    n = len(length)
    vj = np.zeros(n + 1)
    vj[1:n] = np.minimum(vmax[:-1], vmax[1:])
    vj[1:n][stop_after[:-1]] = 0.0
    vl = vj.tolist()
    lengths = length.tolist()
    for i in range(n - 1, -1, -1):
        if vl[i] > vl[i + 1]:
            vl[i] = min(vl[i], reachable_speed(vl[i + 1], lengths[i], acceleration, jerk))
    for i in range(1, n + 1):
        if vl[i] > vl[i - 1]:
            vl[i] = min(vl[i], reachable_speed(vl[i - 1], lengths[i - 1], acceleration, jerk))
    return np.array(vl)


def _peak_speeds(length: np.ndarray, vmax: np.ndarray, v0: np.ndarray, v1: np.ndarray,
                 a: float, j: float) -> np.ndarray:
    """The highest peak speed per piece whose rise and fall fit in its length (bisection)."""
    fits = change_distance(v0, vmax, a, j) + change_distance(v1, vmax, a, j) <= length
    lo = np.maximum(v0, v1)
    hi = np.where(fits, vmax, np.maximum(vmax, lo))
    for _ in range(_BISECTIONS):
        mid = 0.5 * (lo + hi)
        ok = change_distance(v0, mid, a, j) + change_distance(v1, mid, a, j) <= length
        lo = np.where(ok, mid, lo)
        hi = np.where(ok, hi, mid)
    return np.where(fits, vmax, lo)


def segment_phases(length: np.ndarray, vmax: np.ndarray, v0: np.ndarray, v1: np.ndarray,
                   a: float, j: float, dwell: np.ndarray | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Phase durations [s] and jerks [m/s^3], (n, 7) each, of the time-optimal profile of each
    piece from v0 to v1 [m/s] (a = 0 at both ends) under its speed limit; a piece of zero
    length holds still for its ``dwell`` [s]."""
    n = len(length)
    dwell = np.zeros(n) if dwell is None else dwell
    moving = length > 0.0
    vp = np.where(moving, _peak_speeds(length, np.where(moving, vmax, 0.0), v0, v1, a, j), 0.0)
    tj1, ta1 = change_phases(vp - v0, a, j)
    tj2, ta2 = change_phases(vp - v1, a, j)
    d_rise = change_distance(v0, vp, a, j)
    d_fall = change_distance(v1, vp, a, j)
    with np.errstate(divide="ignore", invalid="ignore"):
        cruise = np.where(moving, np.maximum(length - d_rise - d_fall, 0.0) / vp, dwell)
    cruise = np.where(np.isfinite(cruise), cruise, 0.0)
    durations = np.stack([tj1, ta1, tj1, cruise, tj2, ta2, tj2], axis=1)
    jerks = np.broadcast_to(np.array([j, 0.0, -j, 0.0, -j, 0.0, j]), (n, 7)).copy()
    jerks[~moving] = 0.0
    return durations, jerks


def plan_speeds(pieces: Pieces, lim: MotionLimits) -> SpeedPlan:
    """The phase table of the pieces under the limits (see the module docstring)."""
    a, j = lim.acceleration, lim.jerk
    length = np.array(pieces.length)
    vmax = np.array(pieces.vmax)
    dwell = np.array(pieces.dwell_s)
    stop = np.array(pieces.stop_after, dtype=bool)
    n = len(length)
    vj = junction_speeds(length, vmax, stop, a, j)
    v0, v1 = vj[:-1], vj[1:]
    durations, jerks = segment_phases(length, vmax, v0, v1, a, j, dwell)
    s = np.zeros((n, 7))
    v = np.zeros((n, 7))
    acc = np.zeros((n, 7))
    sk, vk, ak = np.zeros(n), v0.copy(), np.zeros(n)
    for k in range(7):
        s[:, k], v[:, k], acc[:, k] = sk, vk, ak
        dt, jk = durations[:, k], jerks[:, k]
        sk = sk + dt * (vk + dt * (0.5 * ak + dt * jk / 6.0))
        vk = vk + dt * (ak + 0.5 * dt * jk)
        ak = ak + dt * jk
    vp = v[:, 4] if n else np.zeros(0)
    piece_t = np.concatenate([[0.0], np.cumsum(durations.sum(axis=1))])
    starts = piece_t[:-1, None] + np.concatenate(
        [np.zeros((n, 1)), np.cumsum(durations, axis=1)[:, :-1]], axis=1)
    keep = durations > 0.0
    keep[~keep.any(axis=1), 0] = True  # a piece of no duration keeps one phase
    piece_idx = np.broadcast_to(np.arange(n)[:, None], (n, 7))
    return SpeedPlan(t=starts[keep], piece=piece_idx[keep], s=s[keep], v=v[keep], a=acc[keep],
                     j=jerks[keep], duration=float(piece_t[-1]), v_start=v0, v_peak=vp,
                     v_end=v1)
