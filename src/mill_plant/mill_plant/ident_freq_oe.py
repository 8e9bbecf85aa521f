"""Identification, the order search's fit: a stable model fitted to the sampled FRF at the
excited lines as a ZOH-driven plant responds (frequency-domain output error).

min over a stable num/den of sum_k |g_k - G_d(w_k)|^2 / |g_k|^2, G_d the exact zero-order-
hold response of num/den at the lines (mode by mode, as `ident_zoh`: r (e^{pT} - 1) / p /
(e^{jwT} - e^{pT}) per pole). Separable as `ident_output_error`: the denominator is
`StableDenominator` (Levenberg-Marquardt over its log-coefficients), the numerator the
linear part (variable projection). Started from `ident_order.stable_fit` (Levy and
Sanathanan-Koerner, the nearest stable model where that has an unstable pole).

Why not that fit alone: it fits G(jw) e^{-jwT/2} to the sampled FRF, an approximation a few
percent off at the top lines (2.6 % at 785 rad/s at 1 kHz for a plant falling as 1/s), and
the Sanathanan-Koerner fixed point is not the output-error optimum. A slow pole-zero pair
below the lowest line, seen only as a degree or two of phase at the low lines, comes out
misplaced, and an in-band pole with it (3 to 5 % on the shipped X's poles times 0.7).

Units: rad/s; s; the FRF in m/V as `frf_at_lines` measures it (sampled).
"""

from __future__ import annotations

import numpy as np
import scipy.optimize

from mill_plant.ident_levy import descending_in_s
from mill_plant.ident_output_error import StableDenominator
from mill_plant.ident_zoh import distinct_poles

__all__ = ["zoh_basis", "zoh_freqresp", "fit_sampled_frf"]

LSQ_TOL = 1e-12  # relative step, cost and gradient tolerances of the search
MAX_NFEV = 200  # evaluations of the search at most (each a few dozen lines)
POLE_FLOOR_RTOL = 1e-3  # slowest starting pole, relative to the start's slowest (rad/s)


def zoh_basis(w: np.ndarray, poles: np.ndarray, n_zeros: int, w_ref: float,
              dt: float) -> np.ndarray:
    """(len(w), n_zeros + 1) columns: the exact ZOH response at w (rad/s) of
    (s / w_ref)^i / den(s), den monic with these poles, i = 0..n_zeros (period dt s)."""
    p = distinct_poles(poles)
    full = np.concatenate([p, p[p.imag > 0].conj()])
    z = np.exp(1j * np.asarray(w, float) * dt)
    cols = np.zeros((len(z), n_zeros + 1), complex)
    for j, pj in enumerate(full):
        rj = 1.0 / np.prod(pj - np.delete(full, j))
        beta = np.expm1(pj * dt) / pj if pj != 0 else dt + 0j
        h = beta / (z - np.exp(pj * dt))
        for i in range(n_zeros + 1):
            cols[:, i] += rj * (pj / w_ref) ** i * h
    return cols


def zoh_freqresp(num: np.ndarray, den: np.ndarray, w: np.ndarray, dt: float) -> np.ndarray:
    """The exact ZOH frequency response of a strictly proper num/den (descending powers of
    s) at w rad/s, period dt s."""
    num = np.trim_zeros(np.asarray(num, float), "f")
    den = np.trim_zeros(np.asarray(den, float), "f")
    if len(num) >= len(den):
        raise ValueError("the model must be strictly proper")
    if len(num) == 0:
        return np.zeros(len(np.atleast_1d(w)), complex)
    return zoh_basis(w, np.roots(den), len(num) - 1, 1.0, dt) @ (num[::-1] / den[0])


def _weighted_cost(w: np.ndarray, g: np.ndarray, num: np.ndarray, den: np.ndarray,
                   dt: float) -> float:
    with np.errstate(all="ignore"):
        r = (g - zoh_freqresp(num, den, w, dt)) / np.abs(g)
    c = float(np.sum(np.abs(r) ** 2))
    return c if np.isfinite(c) else np.inf


def fit_sampled_frf(w: np.ndarray, g: np.ndarray, num0: np.ndarray, den0: np.ndarray,
                    dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The stable num/den (descending powers of s, den monic; orders of num0/den0) whose
    exact ZOH response best fits the sampled FRF g (m/V) at w (rad/s) in relative terms,
    searched from num0/den0; the start itself where the search does not improve on it."""
    w = np.asarray(w, float)
    g = np.asarray(g, complex)
    num0 = np.trim_zeros(np.asarray(num0, float), "f")
    den0 = np.asarray(den0, float) / float(den0[0])
    n_zeros = len(num0) - 1
    wt = 1.0 / np.abs(g)
    w_ref = float(np.sqrt(w.min() * w.max()))
    stable = StableDenominator(len(den0) - 1)
    p0 = np.roots(den0)
    floor = POLE_FLOOR_RTOL * max(float(np.min(np.abs(p0))), 1e-9)
    rhs = np.concatenate([(g * wt).real, (g * wt).imag])

    def linear(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        b = zoh_basis(w, stable.poles(theta), n_zeros, w_ref, dt) * wt[:, None]
        a = np.vstack([b.real, b.imag])
        if not np.all(np.isfinite(a)):
            raise ValueError("the basis overflowed")  # LAPACK is not handed a NaN
        sc = np.linalg.norm(a, axis=0)
        sc[sc == 0] = 1.0
        return a, np.linalg.lstsq(a / sc, rhs, rcond=None)[0] / sc

    def residuals(theta: np.ndarray) -> np.ndarray:
        with np.errstate(all="ignore"):
            try:
                a, beta = linear(theta)
                r = rhs - a @ beta
            except (np.linalg.LinAlgError, ValueError):
                return np.full(len(rhs), 1e3)
        return r if np.all(np.isfinite(r)) else np.full(len(rhs), 1e3)

    start = _weighted_cost(w, g, num0, den0, dt)
    try:
        with np.errstate(all="ignore"):
            sol = scipy.optimize.least_squares(
                residuals, stable.from_poles(p0, floor), method="lm", x_scale="jac",
                xtol=LSQ_TOL, ftol=LSQ_TOL, gtol=LSQ_TOL, max_nfev=MAX_NFEV)
            _, beta = linear(sol.x)
            num = descending_in_s(beta, w_ref)
            den = np.real(np.poly(stable.poles(sol.x)))
    except (np.linalg.LinAlgError, ValueError):
        return num0, den0
    if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        return num0, den0
    return (num, den) if _weighted_cost(w, g, num, den, dt) < start else (num0, den0)
