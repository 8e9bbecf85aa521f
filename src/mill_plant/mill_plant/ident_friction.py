"""Dry friction at an axis' input, estimated from excitation records at two amplitudes.

The friction of `mill_common.machine.Friction` acts on the command: while the axis slides
it takes `coulomb_v` against the velocity; while it stands (|v| below a threshold) a
command of at most `static_v` moves nothing, a larger one breaks away less `coulomb_v`.
The plant behind it is linear: with the friction known, the input that reaches the plant
(`effective_input`, from the command and the measured velocity) and the position are a
linear pair again, at every amplitude.

Friction is estimated where the identification and verification FRFs disagree (the
describing function of friction depends on the amplitude, `ident_linearity`): the
Coulomb level (and the static level as a multiple of it) whose effective inputs make the
two FRFs agree best, searched over `COULOMB_GRID_V` x `STATIC_RATIOS` and refined by a
golden-section search on the Coulomb level. It is kept only where it removes most of the
disagreement (`KEEP_FRACTION`): a nonlinearity that is not dry friction (a clamp) is not
taken for one.

Units: V, m, m/s.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = ["COULOMB_GRID_V", "STATIC_RATIOS", "KEEP_FRACTION", "FrictionFit",
           "standing_velocity_m_s", "effective_input", "backward_velocity",
           "estimate_friction"]

COULOMB_GRID_V = tuple(float(v) for v in np.geomspace(1e-3, 1.0, 31))  # the search grid
STATIC_RATIOS = (1.0, 1.5, 2.0, 3.0)  # static level / Coulomb level tried
KEEP_FRACTION = 0.5  # kept when it leaves at most this share of the disagreement
GOLDEN_STEPS = 24  # golden-section steps on the Coulomb level around the grid's best


@dataclass(frozen=True)
class FrictionFit:
    """The estimate: static and Coulomb levels (V), the disagreement with it and without
    friction (the mismatch function's values), and whether it is kept."""

    static_v: float
    coulomb_v: float
    mismatch: float
    mismatch_without: float

    @property
    def kept(self) -> bool:
        return self.coulomb_v > 0.0 and self.mismatch <= KEEP_FRACTION * self.mismatch_without


def standing_velocity_m_s(encoder_m: float, rate_hz: float) -> float:
    """The velocity (m/s) below which an axis counts as standing: half an encoder count per
    tick (the encoder's difference cannot tell slower motion from none)."""
    return 0.5 * float(encoder_m) * float(rate_hz)


def backward_velocity(y_m: np.ndarray, rate_hz: float) -> np.ndarray:
    """v_k = (y_k - y_{k-1}) rate (m/s), v_0 = 0: the velocity the command of tick k sees."""
    y = np.asarray(y_m, float)
    v = np.zeros(len(y))
    v[1:] = np.diff(y) * float(rate_hz)
    return v


def effective_input(u_v: np.ndarray, v_m_s: np.ndarray, static_v: float, coulomb_v: float,
                    stuck_m_s: float) -> np.ndarray:
    """The input that reaches the plant (V) for commands `u_v` at velocities `v_m_s`:
    u - coulomb sign(v) while sliding; standing (|v| < stuck_m_s), 0 for |u| <= static and
    u - coulomb sign(u) above it."""
    u = np.asarray(u_v, float)
    v = np.asarray(v_m_s, float)
    sliding = u - coulomb_v * np.sign(v)
    breaking = np.where(np.abs(u) <= static_v, 0.0, u - coulomb_v * np.sign(u))
    return np.where(np.abs(v) < stuck_m_s, breaking, sliding)


def estimate_friction(mismatch: Callable[[float, float], float]) -> FrictionFit:
    """The (static, Coulomb) levels (V) minimising `mismatch(static_v, coulomb_v)` (the
    disagreement of the two amplitudes' FRFs with those effective inputs; (0, 0): the
    commands as they are)."""
    without = float(mismatch(0.0, 0.0))
    best = (without, 0.0, 0.0)
    for c in COULOMB_GRID_V:
        for r in STATIC_RATIOS:
            m = float(mismatch(r * c, c))
            if m < best[0]:
                best = (m, r * c, c)
    m0, s0, c0 = best
    if c0 == 0.0:
        return FrictionFit(0.0, 0.0, without, without)
    ratio = s0 / c0
    step = COULOMB_GRID_V[1] / COULOMB_GRID_V[0]
    lo, hi = math.log(c0 / step), math.log(c0 * step)  # the grid's neighbours
    g = (math.sqrt(5.0) - 1.0) / 2.0

    def at(x: float) -> float:
        return float(mismatch(ratio * math.exp(x), math.exp(x)))

    a, b = hi - g * (hi - lo), lo + g * (hi - lo)
    fa, fb = at(a), at(b)
    for _ in range(GOLDEN_STEPS):
        if fa < fb:
            hi, b, fb = b, a, fa
            a = hi - g * (hi - lo)
            fa = at(a)
        else:
            lo, a, fa = a, b, fb
            b = lo + g * (hi - lo)
            fb = at(b)
    x, m = (a, fa) if fa < fb else (b, fb)
    if m < m0:
        return FrictionFit(ratio * math.exp(x), math.exp(x), m, without)
    return FrictionFit(s0, c0, m0, without)
