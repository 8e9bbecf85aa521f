"""Tones in a record: periodic disturbances found, measured and removed (commissioning).

A position disturbance at the plant output (a spindle-synchronous vibration, ...) shows in
every record as a narrow line. `find_tones` finds them in a record of the machine at rest
(Hann-windowed spectrum, a line far above its neighbourhood's median and above an absolute
floor, its frequency refined by least squares), merged over the axes; `fit_tones` measures
known tones in any record (least squares on cos/sin columns, optionally beside other
columns, such as a step response's smooth basis) and returns the record without them.

Units: m, s, rad/s; records are (n, 3) arrays per tick (x, y, z).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["Tone", "find_tones", "fit_tones", "line_columns", "smooth_basis", "harmonic_number",
           "HARMONIC_RTOL"]

# A line counts as a tone when its amplitude exceeds this many times the median of its
# neighbourhood (+-NEIGHBOURS bins) and the absolute floor given to find_tones.
PROMINENCE = 10.0
NEIGHBOURS = 25
# A tone's amplitude must exceed this many times the RMS left by it and the stronger tones.
NOISE_FACTOR = 2.0
# Tones on different axes within this many bins are one tone.
MERGE_BINS = 1.5
# The lowest tone frequency, in bins of the record (below: drift, not a tone).
MIN_BIN = 3
HARMONIC_RTOL = 1e-3  # a frequency within this (relative) of k w0 is harmonic k of w0


def harmonic_number(w_rad_s: float, w0_rad_s: float, rtol: float = HARMONIC_RTOL) -> int | None:
    """k >= 1 when `w_rad_s` is within `rtol` (relative) of k x `w0_rad_s`, else None."""
    k = w_rad_s / w0_rad_s
    h = int(round(k))
    return h if h >= 1 and abs(k - h) <= rtol * h else None


@dataclass(frozen=True)
class Tone:
    """A sinusoid at `frequency_rad_s` with per-axis amplitude (m) and phase (rad) at the
    record's first tick: d_i(t) = a_i sin(w t + phi_i)."""

    frequency_rad_s: float
    amplitude_m: tuple[float, float, float]
    phase_rad: tuple[float, float, float]

    def advanced(self, shift_rad: float) -> Tone:
        """The tone with every axis' phase advanced by `shift_rad` (rad)."""
        return Tone(self.frequency_rad_s, self.amplitude_m,
                    tuple(p + shift_rad for p in self.phase_rad))  # type: ignore[arg-type]


def _columns(t: np.ndarray, freqs: Sequence[float]) -> np.ndarray:
    cols = []
    for w in freqs:
        cols += [np.sin(w * t), np.cos(w * t)]
    return np.column_stack(cols) if cols else np.zeros((len(t), 0))


def fit_tones(y: np.ndarray, rate_hz: float, freqs: Sequence[float],
              extra: np.ndarray | None = None) -> tuple[list[Tone], np.ndarray]:
    """(tones at `freqs` with their amplitudes and phases, y without them) by least squares
    per axis on sin/cos columns, a constant and a ramp, and `extra` columns (n, m) if given.
    y: (n,) or (n, 3) in m."""
    y2 = np.asarray(y, float).reshape(len(y), -1)
    n = len(y2)
    t = np.arange(n) / rate_hz
    tc = _columns(t, freqs)
    base = [np.ones(n), (t - t.mean()) / max(float(np.ptp(t)), 1e-12)]
    a = np.column_stack([tc, *base] + ([extra] if extra is not None else []))
    scale = np.linalg.norm(a, axis=0)
    scale[scale == 0] = 1.0
    coef = np.linalg.lstsq(a / scale, y2, rcond=None)[0] / scale[:, None]
    tonal = tc @ coef[:tc.shape[1]]
    tones = []
    for j, w in enumerate(freqs):
        s, c = coef[2 * j], coef[2 * j + 1]
        amp = np.hypot(s, c)
        ph = np.arctan2(c, s)
        tones.append(Tone(float(w), tuple(float(v) for v in _three(amp)),  # type: ignore[arg-type]
                          tuple(float(v) for v in _three(ph))))  # type: ignore[arg-type]
    clean = (y2 - tonal).reshape(np.shape(y))
    return tones, clean


def _three(v: np.ndarray) -> np.ndarray:
    out = np.zeros(3)
    out[:len(v)] = v[:3]
    return out


def _refine(y: np.ndarray, rate_hz: float, w0: float, dw: float) -> float:
    """The frequency near w0 (+- dw) whose sinusoid explains most of y (summed over axes)."""
    import scipy.optimize

    t = np.arange(len(y)) / rate_hz
    yc = y - y.mean(axis=0)

    def neg_power(w: float) -> float:
        c = _columns(t, [w])
        coef = np.linalg.lstsq(c, yc, rcond=None)[0]
        return -float(np.sum((c @ coef) ** 2))

    res = scipy.optimize.minimize_scalar(neg_power, bounds=(w0 - dw, w0 + dw),
                                         method="bounded", options={"xatol": 1e-5 * w0})
    return float(res.x)


def find_tones(y: np.ndarray, rate_hz: float, floor_m: float,
               max_tones: int = 6) -> list[Tone]:
    """The tones of a record (n, 3) m, strongest first, merged over the axes: lines
    PROMINENCE times above their neighbourhood's median, above `floor_m` (amplitude) and
    above NOISE_FACTOR times the RMS of what the stronger tones leave (a broadband noise is
    no tone however its spectrum looks)."""
    y = np.asarray(y, float)
    n = len(y)
    if n < 8 * MIN_BIN:
        return []
    win = np.hanning(n)
    t = np.arange(n) / rate_hz
    found: list[tuple[float, float]] = []  # (bin, amplitude)
    for i in range(y.shape[1]):
        yi = y[:, i] - np.polyval(np.polyfit(t, y[:, i], 1), t)
        spec = np.abs(np.fft.rfft(yi * win)) * 4.0 / n  # a sinusoid's amplitude at its bin
        for k in range(MIN_BIN, len(spec) - 1):
            if not (spec[k] >= spec[k - 1] and spec[k] > spec[k + 1]):
                continue
            lo, hi = max(1, k - NEIGHBOURS), min(len(spec), k + NEIGHBOURS + 1)
            med = float(np.median(spec[lo:hi]))
            if spec[k] > max(PROMINENCE * med, floor_m):
                found.append((float(k), float(spec[k])))
    found.sort(key=lambda f: -f[1])
    bins: list[float] = []
    for kb, _ in found:
        if all(abs(kb - b) > MERGE_BINS for b in bins):
            bins.append(kb)
    w_bin = 2.0 * np.pi * rate_hz / n
    freqs: list[float] = []
    tones: list[Tone] = []
    rest_y = y
    for b in bins[:max_tones]:
        w = _refine(rest_y, rate_hz, b * w_bin, w_bin)  # the stronger tones removed
        trial, rest = fit_tones(y, rate_hz, [*freqs, w])
        noise = np.sqrt(np.mean(rest ** 2, axis=0))
        if np.any(np.asarray(trial[-1].amplitude_m) > NOISE_FACTOR * noise[:3]):
            freqs.append(w)
            tones = trial
            rest_y = rest
        else:
            break  # the strongest line left is noise: so are the weaker ones
    return sorted(tones, key=lambda tn: -max(tn.amplitude_m))


def line_columns(n: int, period_ticks: int, harmonics: Sequence[int]) -> np.ndarray:
    """(n, 2 len(harmonics)) sin/cos columns of the excited lines of a P-tick period over
    n ticks: beside tones in `fit_tones`, so a tone's fit takes nothing of the excitation."""
    k = np.arange(n)
    cols = []
    for h in harmonics:
        ph = 2.0 * np.pi * ((h * k) % period_ticks) / period_ticks
        cols += [np.sin(ph), np.cos(ph)]
    return np.column_stack(cols) if cols else np.zeros((n, 0))


def smooth_basis(n: int, knots: int) -> np.ndarray:
    """(n, knots + 1) columns of piecewise-linear hat functions on `knots` equal intervals:
    a smooth response (a step's) beside tones in `fit_tones`."""
    x = np.linspace(0.0, knots, n)
    centres = np.arange(knots + 1)
    return np.maximum(0.0, 1.0 - np.abs(x[:, None] - centres[None, :]))
