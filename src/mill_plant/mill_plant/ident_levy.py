"""Identification, step 2: a continuous transfer function fitted to the measured FRF.

Levy's linearised least squares (the equation error b(jw) - g a(jw)), then
Sanathanan-Koerner iterations: each divides the equation error by the previous denominator,
so the fit converges to the output error |g - b/a|. The frequency s is normalised by a
reference w_ref for conditioning (coefficients are in s' = s / w_ref, ascending, internally).
The result is the starting model of the time-domain refinement (`ident_output_error`).
"""

from __future__ import annotations

import numpy as np

__all__ = ["check_order", "descending_in_s", "fit_tf_frequency"]

# Floor of |g| in the default relative weights 1/|g| (m/V): keeps a zero sample finite.
_MIN_MAGNITUDE = 1e-300


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


def check_order(n_poles: int, n_zeros: int, n_lines: int) -> None:
    """Refuse an improper model, or one with more parameters than the lines determine
    (each line gives two real equations; the denominator is monic)."""
    if n_poles < 1 or n_zeros < 0:
        raise ValueError("need n_poles >= 1 and n_zeros >= 0")
    if n_zeros > n_poles:
        raise ValueError(f"improper model: {n_zeros} zeros > {n_poles} poles")
    n_par = n_poles + n_zeros + 1
    if n_par > 2 * n_lines - 1:
        raise ValueError(f"order too high: {_plural(n_poles, 'pole')} + "
                         f"{_plural(n_zeros, 'zero')} need {n_par} parameters, the data has "
                         f"{_plural(n_lines, 'excited line')}")


def descending_in_s(coef_scaled: np.ndarray, w_ref: float) -> np.ndarray:
    """Ascending coefficients in s' = s / w_ref -> descending coefficients in s (rad/s)."""
    c = np.asarray(coef_scaled, float) / w_ref ** np.arange(len(coef_scaled))
    return c[::-1].copy()


def fit_tf_frequency(w: np.ndarray, g: np.ndarray, n_poles: int, n_zeros: int,
                     weights: np.ndarray | None = None, n_iter: int = 15,
                     w_ref: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Continuous TF num/den (descending powers, den monic) fitted to FRF data g(jw).

    w in rad/s. Levy's linearised least squares, then `n_iter` Sanathanan-Koerner iterations.
    s is normalised by w_ref (default: geometric mean of the band). weights default to 1 / |g|
    (relative error, suited to FRFs spanning decades). Units follow g (e.g. m/V).
    """
    w = np.asarray(w, float).ravel()
    g = np.asarray(g, complex).ravel()
    if w.shape != g.shape or not (np.all(np.isfinite(w)) and np.all(np.isfinite(g))):
        raise ValueError("w and g must be finite arrays of the same length")
    if np.any(w <= 0):
        raise ValueError("frequencies must be positive")
    check_order(n_poles, n_zeros, len(w))
    wt = (1.0 / np.maximum(np.abs(g), _MIN_MAGNITUDE) if weights is None
          else np.asarray(weights, float))
    if wt.shape != w.shape or np.any(wt < 0) or not np.all(np.isfinite(wt)):
        raise ValueError("weights must be finite, >= 0 and one per line")
    if w_ref is None:
        w_ref = float(np.sqrt(w.min() * w.max()))
    s = 1j * w / w_ref
    vb = s[:, None] ** np.arange(n_zeros + 1)[None, :]  # numerator columns s'^0..s'^m
    va = s[:, None] ** np.arange(n_poles)[None, :]  # denominator columns s'^0..s'^(n-1)
    a_prev = np.ones_like(s)  # Levy: no division in the first pass
    a = np.zeros(n_poles)
    b = np.zeros(n_zeros + 1)
    for _ in range(n_iter + 1):
        f = wt / a_prev
        m = np.hstack([vb * f[:, None], -va * (g * f)[:, None]])
        rhs = g * f * s ** n_poles
        mr = np.vstack([m.real, m.imag])
        rr = np.concatenate([rhs.real, rhs.imag])
        scale = np.linalg.norm(mr, axis=0)  # column scaling for the least squares
        scale[scale == 0] = 1.0
        x = np.linalg.lstsq(mr / scale, rr, rcond=None)[0] / scale
        b, a = x[:n_zeros + 1], x[n_zeros + 1:]
        a_prev = va @ a + s ** n_poles
    num = descending_in_s(b, w_ref)
    den = descending_in_s(np.append(a, 1.0), w_ref)
    return num / den[0], den / den[0]
