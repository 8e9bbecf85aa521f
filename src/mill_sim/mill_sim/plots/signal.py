"""Signal helpers of the report pages (numpy only): envelopes, spectra, scale factors."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["envelope", "envelope_bins", "minmax_indices", "amplitude_spectrum",
           "peak_decimate", "nice_factor", "alias_hz", "sample_rate_hz"]


def envelope(t: np.ndarray, y: np.ndarray, bins: int
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(bin centres, min, max) of y over `bins` equal bins of t (t ascending); bins without
    a finite sample are left out. Drawn as a band, a periodic signal of any frequency shows
    its full range in every bin (no moire from the sampling of a line by the pixels)."""
    ok = np.isfinite(t) & np.isfinite(y)
    t, y = t[ok], y[ok]
    if not len(t):
        return np.zeros(0), np.zeros(0), np.zeros(0)
    t0, t1 = float(t[0]), float(t[-1])
    width = (t1 - t0) / bins if t1 > t0 else 1.0
    b = np.clip(((t - t0) / width).astype(np.int64), 0, bins - 1)
    starts = np.flatnonzero(np.r_[True, b[1:] != b[:-1]])
    return t0 + (b[starts] + 0.5) * width, np.minimum.reduceat(y, starts), \
        np.maximum.reduceat(y, starts)


def envelope_bins(t: np.ndarray, y: np.ndarray, pixels: int) -> int:
    """Bins for `envelope` over `pixels` columns: one per column, fewer where an
    oscillation of y spans 1 to 8 columns per period (drawn per column it would show as a
    serrated band that beats with the columns): then one bin per period of the slowest such
    oscillation whose amplitude is at least a tenth of the largest there and a twentieth of
    half the signal's range (1st to 99th percentile)."""
    ok = np.isfinite(t) & np.isfinite(y)
    if np.count_nonzero(ok) < 16 or pixels < 2:
        return max(1, pixels)
    tt, yy = t[ok], y[ok]
    duration = float(tt[-1] - tt[0])
    if not duration > 0:
        return pixels
    rate = (len(tt) - 1) / duration
    f, a = amplitude_spectrum(yy, rate)
    px = duration / pixels
    band = (f >= 1.0 / (8 * px)) & (f <= 1.0 / px)
    if not np.any(band):
        return pixels
    lo, hi = np.percentile(yy, [1.0, 99.0])  # a start transient does not set the scale
    top = float(a[band].max())
    if not (hi > lo and top > 0):  # constant (or nearly): nothing oscillates
        return pixels
    strong = band & (a >= 0.1 * top) & (a >= 0.05 * 0.5 * float(hi - lo))
    if not np.any(strong):
        return pixels
    period = 1.0 / float(f[strong][0])
    return int(max(1, min(pixels, math.floor(duration / period))))


def minmax_indices(y: np.ndarray, bins: int) -> np.ndarray:
    """Indices (ascending) of the smallest and largest finite y in each of `bins` equal
    runs of samples: a line through them covers the same pixels as the whole line."""
    n = len(y)
    if n <= 2 * bins:
        return np.arange(n)
    edges = np.linspace(0, n, bins + 1).astype(np.int64)
    filled = np.where(np.isfinite(y), y, np.nan)
    keep = [0, n - 1]
    for a, b in zip(edges[:-1], edges[1:]):
        seg = filled[a:b]
        if np.all(np.isnan(seg)):
            continue
        keep += [a + int(np.nanargmin(seg)), a + int(np.nanargmax(seg))]
    return np.unique(keep)


def sample_rate_hz(stamps_ns: np.ndarray) -> float:
    """The sampling rate [Hz] of a run from its stamps (median step; NaN below 2 stamps)."""
    if len(stamps_ns) < 2:
        return math.nan
    return 1e9 / float(np.median(np.diff(stamps_ns)))


def amplitude_spectrum(x: np.ndarray, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """(frequency [Hz], amplitude) of a (N,) or (N, k) series: the amplitude of a sinusoid
    (Hann window, mean removed; the k components combined root-sum-square), in the units
    of x; rows with a NaN are dropped. Empty arrays below 16 samples."""
    x = np.asarray(x, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    x = x[np.all(np.isfinite(x), axis=1)]
    if len(x) < 16:
        return np.zeros(0), np.zeros(0)
    w = np.hanning(len(x))
    spec = np.fft.rfft((x - x.mean(axis=0)) * w[:, None], axis=0)
    amp = 2.0 * np.sqrt(np.sum(np.abs(spec) ** 2, axis=1)) / w.sum()
    return np.fft.rfftfreq(len(x), 1.0 / rate_hz), amp


def peak_decimate(f: np.ndarray, a: np.ndarray, bins: int = 1500
                  ) -> tuple[np.ndarray, np.ndarray]:
    """At most `bins` points of a spectrum for a log frequency axis: in each log-spaced bin
    the largest amplitude at its frequency (peaks are kept); f = 0 is left out."""
    pos = f > 0
    f, a = f[pos], a[pos]
    if len(f) <= bins:
        return f, a
    edges = np.geomspace(f[0], f[-1] * (1 + 1e-12), bins + 1)
    b = np.searchsorted(edges, f, side="right") - 1
    starts = np.flatnonzero(np.r_[True, b[1:] != b[:-1]])
    ends = np.r_[starts[1:], len(f)]
    idx = np.array([s + int(np.argmax(a[s:e])) for s, e in zip(starts, ends)])
    return f[idx], a[idx]


def nice_factor(errors: np.ndarray, size: float, share: float = 0.2) -> int:
    """A magnification of 1, 2, 5 x 10^k such that the 99th percentile of |errors| drawn
    magnified spans at most `share` of `size` (same units); 1 without an error."""
    e = np.abs(errors[np.isfinite(errors)])
    if not e.size or not size > 0:
        return 1
    p99 = float(np.percentile(e, 99))
    if not p99 > 0:
        return 1
    target = share * size / p99
    if target < 1:
        return 1
    k = 10 ** math.floor(math.log10(target))
    for m in (5, 2, 1):
        if m * k <= target:
            return int(m * k)
    return int(k)


def alias_hz(f_hz: float, rate_hz: float) -> float:
    """Where a tone of f_hz appears when sampled at rate_hz (folded into [0, rate/2])."""
    r = math.fmod(f_hz, rate_hz)
    return min(r, rate_hz - r)
