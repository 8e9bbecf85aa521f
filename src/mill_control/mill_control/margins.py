"""Gain, phase and modulus margins of a discrete SISO loop (the stability gate's figures).

python-control's `stability_margins` defines them (tests/mill_control/test_margins.py
compares the two); here they are read on a dense log grid up to Nyquist plus fine grids
around lightly damped poles, every crossing refined by root finding. Frequencies in rad/s.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = ["LoopMargins", "loop_margins", "margin_grid"]

_GRID_POINTS = 3000
_W_MIN = 1e-4  # rad/s, lowest frequency of the margin grid
_ON_CIRCLE = 1e-9  # a discrete pole this close to |z| = 1 is an internal model's
_PEAK_WIDTH_MIN = 1e-7  # of Nyquist: the narrowest resonance the fine grids resolve
_ROOT_RTOL = 1e-12  # crossover frequencies refined to this (relative, brentq)
_NYQUIST_REAL_RTOL = 1e-9  # L(Nyquist) is real when |Im L| <= this * |L|
_MODULUS_XATOL = 1e-10  # the closest approach to -1 located to this (relative to w)


@dataclass(frozen=True)
class LoopMargins:
    """Margins of a SISO loop L, as python-control's `stability_margins` defines them.

    gain_margin_db: 20 log10(1/|L|) at the phase crossover (L real and negative) whose
    |log gain margin| is smallest (inf: none); phase_margin_deg: arg L + 180 wrapped to
    [-180, 180) at the gain crossover (|L| = 1) whose |PM| is smallest (inf: none), and
    crossover_rad_s is that same crossing (nan: none); modulus_margin: the smallest
    distance of L to -1, min |1 + L| = 1 / max |S| (at modulus_rad_s).
    """

    gain_margin_db: float
    phase_margin_deg: float
    crossover_rad_s: float
    phase_crossover_rad_s: float
    modulus_margin: float
    modulus_rad_s: float


def margin_grid(dt: float, poles: np.ndarray | None = None) -> np.ndarray:
    """The frequencies (rad/s) the margins are read on: a log grid from 1e-4 rad/s to
    Nyquist, plus a fine local grid around every lightly damped discrete pole (|z| > 0.99),
    whose resonance is far narrower than the log grid's spacing (the Tustin mode of Kx at
    z = -0.99993 is 0.1 rad/s wide at 3141 rad/s)."""
    wn = math.pi / dt
    parts = [np.geomspace(_W_MIN, wn, _GRID_POINTS)]
    for z in np.atleast_1d(poles if poles is not None else []):
        if abs(z) > 0.99 and z.imag >= 0:
            w0 = abs(math.atan2(z.imag, z.real)) / dt
            # an internal model (|z| = 1) has no width: the floor
            width = max(abs(math.log(abs(z))) / dt, _PEAK_WIDTH_MIN * wn)
            offs = np.geomspace(width * 1e-2, max(width * 1e3, 1e-3 * max(w0, 1.0)), 60)
            centre = [w0] if abs(z) < 1.0 - _ON_CIRCLE else []  # L is infinite on the pole
            parts.append(np.concatenate([w0 - offs, centre, w0 + offs]))
    w = np.unique(np.concatenate(parts))
    return w[(w >= _W_MIN) & (w <= wn)]


def loop_margins(loop: Callable[[np.ndarray], np.ndarray], dt: float,
                 poles: np.ndarray | None = None) -> LoopMargins:
    """Margins of the discrete SISO loop L(w) (w in rad/s, up to Nyquist pi/dt).

    Read on `margin_grid(dt, poles)` (poles: the loop's discrete poles, for the fine grids
    around resonances), every sign change refined by root finding and the closest
    approach to -1 by a bounded scalar search around the grid minimum.
    """
    import scipy.optimize  # (scipy imported where used: a cached gate imports none)

    wn = math.pi / dt
    w = margin_grid(dt, poles)
    h = loop(w)

    def one(x: float) -> complex:
        return complex(loop(np.array([x]))[0])

    # gain crossovers: log|L| changes sign
    lg = np.log(np.abs(h))
    pms, wcs = [], []
    for i in np.nonzero(np.sign(lg[:-1]) * np.sign(lg[1:]) < 0)[0]:
        wc = scipy.optimize.brentq(lambda x: math.log(abs(one(x))), w[i], w[i + 1],
                                   xtol=_ROOT_RTOL * w[i], rtol=_ROOT_RTOL)
        pm = math.degrees(math.atan2(one(wc).imag, one(wc).real)) + 180.0
        pms.append((pm + 180.0) % 360.0 - 180.0)
        wcs.append(wc)
    # phase crossovers: Im L changes sign with Re L < 0 (and Nyquist itself if L(-1) < 0)
    gms, wps = [], []
    im = h.imag
    for i in np.nonzero(np.sign(im[:-1]) * np.sign(im[1:]) < 0)[0]:
        wp = scipy.optimize.brentq(lambda x: one(x).imag, w[i], w[i + 1],
                                   xtol=_ROOT_RTOL * w[i], rtol=_ROOT_RTOL)
        v = one(wp)
        if v.real < 0:
            gms.append(-20.0 * math.log10(abs(v)))
            wps.append(wp)
    if h[-1].real < 0 and abs(h[-1].imag) <= _NYQUIST_REAL_RTOL * abs(h[-1]):
        gms.append(-20.0 * math.log10(abs(h[-1])))
        wps.append(wn)
    if gms:
        j = int(np.argmin(np.abs(gms)))
        gm, wp = gms[j], wps[j]
    else:
        gm, wp = math.inf, math.nan
    if pms:  # the crossing nearest to -1 in angle, reported with its own frequency
        j = int(np.argmin(np.abs(pms)))
        pm, wc = pms[j], wcs[j]
    else:
        pm, wc = math.inf, math.nan
    dist = np.abs(1.0 + h)
    near = int(np.argmin(dist))
    lo, hi = w[max(near - 1, 0)], w[min(near + 1, len(w) - 1)]
    best = scipy.optimize.minimize_scalar(lambda x: abs(1.0 + one(x)), bounds=(lo, hi),
                                          method="bounded", options={"xatol": _MODULUS_XATOL * lo})
    mm, wm = ((float(best.fun), float(best.x)) if best.success and best.fun < dist[near]
              else (float(dist[near]), float(w[near])))
    return LoopMargins(gm, pm, wc, wp, mm, wm)
