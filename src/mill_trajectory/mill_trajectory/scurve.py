"""Jerk-limited, time-optimal, rest-to-rest seven-phase S-curve of a path parameter s.

Units: s in metres, t in seconds, limits in m/s, m/s^2, m/s^3 along the path.

The profile is symmetric: jerk +j for ``t_j``, constant acceleration for ``t_a``, jerk -j for
``t_j``, cruise for ``t_v``, then the mirror image. The deceleration half is evaluated as the
mirror of the acceleration half (``s(t) = L - s(T - t)``), so the end is reached exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


def _check_positive(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value) or value <= 0.0:
        raise ValueError(f"scurve: {name} must be finite and > 0, got {value!r}")
    return value


@dataclass(frozen=True)
class ScurveLimits:
    """Path limits: velocity [m/s], acceleration [m/s^2], jerk [m/s^3]; all finite and > 0."""

    velocity: float
    acceleration: float
    jerk: float

    def __post_init__(self) -> None:
        for name in ("velocity", "acceleration", "jerk"):
            object.__setattr__(self, name, _check_positive(name, getattr(self, name)))


@dataclass(frozen=True)
class ScurveProfile:
    """A planned rest-to-rest S-curve.

    ``t_j``, ``t_a``, ``t_v`` are the jerk, constant-acceleration and cruise phase durations [s];
    ``duration = 4 t_j + 2 t_a + t_v`` [s]; ``length`` [m].
    """

    length: float
    limits: ScurveLimits
    t_j: float
    t_a: float
    t_v: float
    duration: float
    # Boundary states of the acceleration half, computed once in __post_init__.
    _times: np.ndarray = field(init=False, repr=False, compare=False)
    _states: np.ndarray = field(init=False, repr=False, compare=False)
    _jerks: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        j = self.limits.jerk
        t_j, t_a = self.t_j, self.t_a
        a1 = j * t_j
        v1 = 0.5 * j * t_j**2
        s1 = j * t_j**3 / 6.0
        v2 = v1 + a1 * t_a
        s2 = s1 + v1 * t_a + 0.5 * a1 * t_a**2
        v3 = v2 + a1 * t_j - 0.5 * j * t_j**2
        s3 = s2 + v2 * t_j + 0.5 * a1 * t_j**2 - j * t_j**3 / 6.0
        half = 0.5 * self.length
        # Piece k starts at _times[k] with state (s, v, a) = _states[k] and jerk _jerks[k].
        times = np.array([0.0, t_j, t_j + t_a, 2.0 * t_j + t_a, 0.5 * self.duration])
        states = np.array(
            [[0.0, 0.0, 0.0], [s1, v1, a1], [s2, v2, a1], [min(s3, half), v3, 0.0], [half, v3, 0.0]]
        )
        jerks = np.array([j, 0.0, -j, 0.0])
        object.__setattr__(self, "_times", times)
        object.__setattr__(self, "_states", states)
        object.__setattr__(self, "_jerks", jerks)

    def _first_half(self, tau: np.ndarray) -> tuple[np.ndarray, ...]:
        """Exact state of the acceleration half at times tau in [0, duration/2]."""
        k = np.clip(np.searchsorted(self._times[1:4], tau, side="right"), 0, 3)
        dt = tau - self._times[k]
        s0, v0, a0 = self._states[k, 0], self._states[k, 1], self._states[k, 2]
        jk = self._jerks[k]
        s = s0 + dt * (v0 + dt * (0.5 * a0 + dt * jk / 6.0))
        v = v0 + dt * (a0 + 0.5 * dt * jk)
        a = a0 + dt * jk
        # Rounding cleanup only: each piece is monotone between its boundary states.
        s_lo, s_hi = self._states[k, 0], self._states[k + 1, 0]
        v_lo, v_hi = self._states[k, 1], self._states[k + 1, 1]
        a_b0, a_b1 = self._states[k, 2], self._states[k + 1, 2]
        s = np.clip(s, s_lo, s_hi)
        v = np.clip(v, v_lo, v_hi)
        a = np.clip(a, np.minimum(a_b0, a_b1), np.maximum(a_b0, a_b1))
        return s, v, a, jk

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Return (s [m], v [m/s], a [m/s^2], j [m/s^3]) at times t [s], clamped to [0, T]."""
        t_in = np.asarray(t, dtype=float)
        shape = t_in.shape
        tt = np.clip(t_in.reshape(-1), 0.0, self.duration)
        mirrored = tt > 0.5 * self.duration
        tau = np.where(mirrored, self.duration - tt, tt)
        s, v, a, jk = self._first_half(tau)
        s = np.where(mirrored, self.length - s, s)
        a = np.where(mirrored, -a, a)
        end = tt >= self.duration
        s = np.where(end, self.length, s)
        v = np.where(end, 0.0, v)
        a = np.where(end, 0.0, a)
        jk = np.where(end, 0.0, jk)
        return s.reshape(shape), v.reshape(shape), a.reshape(shape), jk.reshape(shape)


def change_phases(dv: np.ndarray, acceleration: float, jerk: float
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Jerk and constant-acceleration phase durations (t_j, t_a) [s] of the time-optimal
    speed change by |dv| [m/s] from rest acceleration to rest acceleration (a = 0 at both
    ends): jerk +-j for t_j, acceleration held for t_a, jerk -+j for t_j."""
    dv = np.abs(np.asarray(dv, dtype=float))
    a, j = acceleration, jerk
    reach = dv > a * a / j
    t_j = np.where(reach, a / j, np.sqrt(dv / j))
    t_a = np.where(reach, dv / a - a / j, 0.0)
    return t_j, t_a


def change_distance(v0: np.ndarray, v1: np.ndarray, acceleration: float, jerk: float
                    ) -> np.ndarray:
    """Distance [m] of the time-optimal jerk-limited speed change v0 -> v1 [m/s], a = 0 at
    both ends: the profile is point-symmetric, so it is the mean speed times the duration."""
    v0, v1 = np.asarray(v0, dtype=float), np.asarray(v1, dtype=float)
    t_j, t_a = change_phases(v1 - v0, acceleration, jerk)
    return 0.5 * (v0 + v1) * (2.0 * t_j + t_a)


def reachable_speed(v0: float, length: float, acceleration: float, jerk: float) -> float:
    """The highest speed [m/s] reachable from v0 [m/s] within ``length`` [m] (a = 0 at both
    ends), closed form: the inverse of `change_distance` in its second argument."""
    a, j = acceleration, jerk
    if length <= 0.0:
        return v0
    # Without reaching a: (2 v0 + D) sqrt(D / j) = L; with x = sqrt(D / j):
    # x^3 + p x + q = 0, p = 2 v0 / j, q = -L / j (one real root; sinh form, no cancellation).
    p, q = 2.0 * v0 / j, -length / j
    r = math.sqrt(p / 3.0) if p > 0.0 else 0.0
    z = 1.5 * q / (p * r) if p * r > 0.0 else -math.inf
    if not math.isfinite(z):  # p nil or negligible against q (a speed of 1e-305 m/s)
        x = (-q) ** (1.0 / 3.0)
    else:
        x = -2.0 * r * math.sinh(math.asinh(z) / 3.0)
    dv = j * x * x
    if dv > a * a / j:
        # a reached: (2 v0 + D)(D / a + a / j) = 2 L, a quadratic in D (stable root)
        qa, qb, qc = 1.0 / a, a / j + 2.0 * v0 / a, 2.0 * v0 * a / j - 2.0 * length
        dv = -2.0 * qc / (qb + math.sqrt(qb * qb - 4.0 * qa * qc))
    return v0 + dv


def plan_scurve(length: float, limits: ScurveLimits) -> ScurveProfile:
    """Plan the time-optimal rest-to-rest S-curve from s=0 to s=length [m] (closed form)."""
    length = float(length)
    if not math.isfinite(length) or length < 0.0:
        raise ValueError(f"scurve: length must be finite and >= 0, got {length!r}")
    v_max, a_max, j_max = limits.velocity, limits.acceleration, limits.jerk
    if length == 0.0:
        return ScurveProfile(length, limits, 0.0, 0.0, 0.0, 0.0)

    # Profile reaching v_max: accel+decel distance is v_max * (2 t_j + t_a).
    if v_max * j_max >= a_max**2:
        t_j = a_max / j_max
        t_a = v_max / a_max - t_j
    else:
        t_j = math.sqrt(v_max / j_max)
        t_a = 0.0
    d_ramp = v_max * (2.0 * t_j + t_a)
    if length >= d_ramp:
        t_v = (length - d_ramp) / v_max
    else:
        # No cruise. Try with a_max reached: length = vp * (a/j + vp/a).
        t_v = 0.0
        t_j = a_max / j_max
        vp = 0.5 * a_max * (-t_j + math.sqrt(t_j**2 + 4.0 * length / a_max))
        if vp >= a_max * t_j:
            t_a = max(vp / a_max - t_j, 0.0)
        else:
            # Triangular acceleration: length = 2 j t_j^3.
            t_j = (0.5 * length / j_max) ** (1.0 / 3.0)
            t_a = 0.0
    duration = 4.0 * t_j + 2.0 * t_a + t_v
    return ScurveProfile(length, limits, t_j, t_a, t_v, duration)
