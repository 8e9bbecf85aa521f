"""Identification, step 1: the measured frequency response of a periodic experiment.

A multisine experiment's records (input u in V, encoder output y in m, per tick) are cut
into whole periods, the leading transient periods dropped, the rest averaged; the DFT of the
averaged period at the excited lines (integer harmonics of the period: exact bins) gives the
FRF G = Y/U (m/V), with its variance from the spread of the single periods. `fit_percent` is
the thesis's score (eq. 2.2) of a model's output or FRF against the measured one.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

__all__ = ["Signal", "as_segments", "PeriodicAverage", "periodic_average", "LineFrf",
           "frf_at_lines", "frf_with_transient", "fit_percent"]

# One experiment's samples, or several separate experiments (segments), each from its start.
Signal = np.ndarray | Sequence[np.ndarray]


def as_segments(u: Signal, y: Signal) -> list[tuple[np.ndarray, np.ndarray]]:
    """[(u, y)] per segment: a list/tuple of 1-D arrays is several experiments."""
    multi = isinstance(u, (list, tuple)) and len(u) > 0 and np.ndim(u[0]) == 1
    us = list(u) if multi else [u]
    ys = list(y) if multi else [y]
    if len(us) != len(ys):
        raise ValueError(f"{len(us)} input segments but {len(ys)} output segments")
    out = []
    for a, b in zip(us, ys):
        a = np.asarray(a, float).ravel()
        b = np.asarray(b, float).ravel()
        if len(a) != len(b):
            raise ValueError(f"input and output lengths differ: {len(a)} and {len(b)} ticks")
        out.append((a, b))
    return out


class PeriodicAverage(NamedTuple):
    """Averaged period of input (V) and output (m), their per-sample standard errors across
    repetitions, and the kept periods (repetitions x P) for line-wise statistics."""

    u_avg: np.ndarray
    y_avg: np.ndarray
    u_se: np.ndarray
    y_se: np.ndarray
    u_periods: np.ndarray
    y_periods: np.ndarray

    @classmethod
    def of_periods(cls, up: np.ndarray, yp: np.ndarray) -> PeriodicAverage:
        """The average of the periods (rows) of input `up` (V) and output `yp` (m)."""
        r = len(up)
        return cls(up.mean(0), yp.mean(0), up.std(0, ddof=1) / np.sqrt(r),
                   yp.std(0, ddof=1) / np.sqrt(r), up, yp)


def periodic_average(u: np.ndarray, y: np.ndarray, period_ticks: int, repetitions: int | None,
                     transient_periods: int = 1) -> PeriodicAverage:
    """Drop `transient_periods`, then average `repetitions` periods of P ticks (all whole
    periods that remain if repetitions is None). Needs at least transient + 2 periods."""
    u = np.asarray(u, float).ravel()
    y = np.asarray(y, float).ravel()
    p = int(period_ticks)
    if p < 2:
        raise ValueError(f"period must be at least 2 ticks, got {period_ticks}")
    if len(u) != len(y):
        raise ValueError(f"input and output lengths differ: {len(u)} and {len(y)} ticks")
    if transient_periods < 0:
        raise ValueError("transient_periods must be >= 0")
    have = len(u) / p
    need = transient_periods + max(2, repetitions or 2)
    if have < need:
        raise ValueError(f"too few periods: got {have:.3g} periods of {p} ticks, need at "
                         f"least {need}")
    r = int(have) - transient_periods if repetitions is None else int(repetitions)
    sl = slice(transient_periods * p, (transient_periods + r) * p)
    return PeriodicAverage.of_periods(u[sl].reshape(r, p), y[sl].reshape(r, p))


class LineFrf(NamedTuple):
    """FRF at the excited lines: g (m/V), its variance (m/V)^2 (standard error squared, from
    the repetitions; NaN without them), and the line spectra of input (V) and output (m)."""

    g: np.ndarray
    g_var: np.ndarray
    u_lines: np.ndarray
    y_lines: np.ndarray


def frf_at_lines(u_avg: np.ndarray, y_avg: np.ndarray, harmonics: Sequence[int],
                 u_periods: np.ndarray | None = None,
                 y_periods: np.ndarray | None = None) -> LineFrf:
    """G = Y / U at harmonics h of one averaged period (DFT bins h; exact for integer periods).

    With the single periods (repetitions x P) the line-wise variance of the mean is estimated
    from the per-period FRFs: var(G) = var_r(G_r) / R.
    """
    u_avg = np.asarray(u_avg, float)
    y_avg = np.asarray(y_avg, float)
    p = len(u_avg)
    h = np.asarray(harmonics, int)
    if len(y_avg) != p:
        raise ValueError("input and output periods differ in length")
    if h.size == 0 or np.any(h < 1) or np.any(2 * h >= p):
        raise ValueError(f"harmonics must lie in 1..{(p - 1) // 2}")
    uf = np.fft.rfft(u_avg)[h] * (2.0 / p)
    yf = np.fft.rfft(y_avg)[h] * (2.0 / p)
    if np.any(uf == 0):
        raise ValueError("the input has no energy on some excited line")
    g = yf / uf
    var = np.full(h.shape, np.nan)
    if u_periods is not None and y_periods is not None and len(u_periods) >= 2:
        gr = np.fft.rfft(y_periods, axis=1)[:, h] / np.fft.rfft(u_periods, axis=1)[:, h]
        var = np.var(gr, axis=0, ddof=1) / len(gr)
    return LineFrf(g, var, uf, yf)


def fit_percent(x: np.ndarray, x_hat: np.ndarray) -> float:
    """Eq. 2.2: 100 (1 - ||x - x^|| / ||x - mean(x)||); real or complex data."""
    x = np.asarray(x).ravel()
    x_hat = np.asarray(x_hat).ravel()
    if x.shape != x_hat.shape:
        raise ValueError(f"shapes differ: {x.shape} and {x_hat.shape}")
    den = np.linalg.norm(x - np.mean(x))
    if den == 0:
        raise ValueError("the measured data is constant: the fit is undefined")
    return float(100.0 * (1.0 - np.linalg.norm(x - x_hat) / den))


def frf_with_transient(u: np.ndarray, y: np.ndarray, harmonics: Sequence[int],
                       free_bins: int = 3, degree: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """G = Y / U at harmonics h of ONE period of a record that is not in steady state (m/V).

    The transient (the loop's free response, not periodic in the window) leaks into every
    bin as a function smooth in frequency; at the bins no line excites it is all there is.
    Per excited bin, the transient of Y and of U is the polynomial of `degree` fitted (least
    squares, complex) to the `free_bins` nearest unexcited bins on each side, and is
    subtracted before the ratio (a local polynomial method). Needs unexcited bins between
    the lines (e.g. odd harmonics only). Returns (G, snr): snr the line's |Y| over the
    scatter of Y about the polynomial at its free bins (the noise there, and what of the
    transient the polynomial misses: a straight line, the default, flags the lines near a
    slow mode's ringing; a quadratic is more accurate there and flags less)."""
    u = np.asarray(u, float)
    y = np.asarray(y, float)
    p = len(u)
    h = np.asarray(harmonics, int)
    if len(y) != p or h.size == 0 or np.any(h < 1) or np.any(2 * h >= p):
        raise ValueError(f"harmonics must lie in 1..{(p - 1) // 2} of a {p}-tick period")
    uf = np.fft.rfft(u)
    yf = np.fft.rfft(y)
    excited = np.zeros(len(uf), bool)
    excited[h] = True
    excited[0] = True  # the mean: not a transient sample
    free = np.nonzero(~excited)[0]
    g = np.empty(len(h), complex)
    snr = np.empty(len(h))
    for i, k in enumerate(h):
        below = free[free < k][-free_bins:]
        above = free[free > k][:free_bins]
        near = np.concatenate([below, above])
        if len(near) < degree + 1:
            raise ValueError(f"line {k}: too few unexcited bins beside it for the transient")
        x = (near - k).astype(float)
        a = np.vander(x, degree + 1)
        coef_u = np.linalg.lstsq(a, uf[near], rcond=None)[0]
        coef_y = np.linalg.lstsq(a, yf[near], rcond=None)[0]
        du = uf[k] - coef_u[-1]
        if du == 0:
            raise ValueError("the input has no energy on some excited line")
        yk = yf[k] - coef_y[-1]
        g[i] = yk / du
        dof = max(len(near) - degree - 1, 1)
        noise = float(np.sqrt(np.sum(np.abs(yf[near] - a @ coef_y) ** 2) / dof))
        snr[i] = abs(yk) / noise if noise > 0 else np.inf
    return g, snr
