"""Exact ZOH responses of a continuous model from rest, mode by mode (for identification).

num(s)/den(s) = sum_j r_j / (s - p_j) (distinct poles): each mode is a first-order
recursion x_{k+1} = e^{p T} x_k + beta u_k (complex for a conjugate pair), exact for an
input held over each tick and well-conditioned however slow or fast the pole. y_k depends on
u_0..u_{k-1}, the plant convention of `mill_plant.sim`.
"""

from __future__ import annotations

import numpy as np
import scipy.signal
from numpy.typing import ArrayLike

__all__ = ["distinct_poles", "mode_states", "response_basis", "simulate_zoh"]

# A pole with |Im| <= REAL_RTOL * max(|p|, 1) is real (snapped to the real axis).
REAL_RTOL = 1e-12
# Poles closer than REPEATED_RTOL (relative) are nudged apart by that order: the partial-
# fraction form needs distinct poles, and a 1e-7 relative change is far below what any
# identified pole is known to.
REPEATED_RTOL = 1e-7


def distinct_poles(poles: ArrayLike) -> np.ndarray:
    """One pole per conjugate pair (Im >= 0), near-real poles snapped to the real axis, and
    (nearly) repeated poles nudged apart so the partial-fraction form exists."""
    p = np.asarray(poles, complex).ravel()
    tol = REAL_RTOL * np.maximum(np.abs(p), 1.0)
    real = np.sort(p[np.abs(p.imag) <= tol].real)
    cplx = p[p.imag > tol]
    if len(real) + 2 * len(cplx) != len(p):
        raise ValueError("complex poles must come in conjugate pairs")
    out = np.concatenate([real + 0j, cplx])
    for i in range(1, len(out)):
        for j in range(i):
            if abs(out[i] - out[j]) < REPEATED_RTOL * max(abs(out[i]), abs(out[j]), 1e-12):
                out[i] *= 1.0 + REPEATED_RTOL * (i + 1)
    return out


def mode_states(u: np.ndarray, p_up: np.ndarray, dt: float) -> list[np.ndarray]:
    """Exact ZOH state of each mode x' = p x + u from rest (u in V, dt in s):
    x_{k+1} = e^{pT} x_k + beta u_k, beta = (e^{pT} - 1) / p."""
    out = []
    for pj in p_up:
        lam = np.exp(pj * dt)
        beta = np.expm1(pj * dt) / pj if pj != 0 else dt + 0j
        if pj.imag == 0:
            out.append(scipy.signal.lfilter([0.0, beta.real], [1.0, -lam.real], u))
        else:
            out.append(scipy.signal.lfilter([0.0, beta], [1.0, -lam], u.astype(complex)))
    return out


def response_basis(u: np.ndarray, poles: np.ndarray, n_zeros: int, w_ref: float, dt: float,
                   free: bool) -> np.ndarray:
    """Columns: responses from rest of (s/w_ref)^i / den(s) (den monic with these poles),
    i = 0..n_zeros, then (if free) the free responses of the modes (real and imaginary)."""
    p = distinct_poles(poles)
    full = np.concatenate([p, p[p.imag > 0].conj()])
    res = [1.0 / np.prod(pj - np.delete(full, j)) for j, pj in enumerate(p)]
    states = mode_states(u, p, dt)
    cols = []
    for i in range(n_zeros + 1):
        col = np.zeros(len(u))
        for pj, rj, xj in zip(p, res, states):
            c = rj * (pj / w_ref) ** i
            col += (c.real * xj) if pj.imag == 0 else 2.0 * (c * xj).real
        cols.append(col)
    if free:
        k = np.arange(len(u))
        for pj in p:
            z = np.exp(pj * dt) ** k
            cols.append(z.real)
            if pj.imag != 0:
                cols.append(z.imag)
    return np.column_stack(cols)


def simulate_zoh(num: ArrayLike, den: ArrayLike, u: np.ndarray,
                 rate_hz: float) -> np.ndarray:
    """Output (m) of num/den (m/V) driven by u (V) held over each tick, from rest."""
    num = np.trim_zeros(np.asarray(num, float), "f")
    den = np.trim_zeros(np.asarray(den, float), "f")
    if len(num) >= len(den):
        raise ValueError("the model must be strictly proper")
    u = np.asarray(u, float).ravel()
    if len(num) == 0:
        return np.zeros(len(u))
    poles = np.roots(den)
    phi = response_basis(u, poles, len(num) - 1, 1.0, 1.0 / rate_hz, False)
    return phi @ (num[::-1] / den[0])


def free_response_basis(den: ArrayLike, n_ticks: int, rate_hz: float) -> np.ndarray:
    """(n_ticks, order) columns spanning the free response of a plant with denominator
    `den` from any initial state: exp(p t) per real pole, its real and imaginary parts per
    complex pair (distinct poles), sampled at the ticks."""
    poles = np.roots(np.trim_zeros(np.asarray(den, float), "f"))
    t = np.arange(int(n_ticks)) / float(rate_hz)
    cols: list[np.ndarray] = []
    for p in poles:
        if p.imag < 0:
            continue  # the pair's columns come from its upper member
        e = np.exp(np.outer(t, [p]))[:, 0]
        cols += [e.real] if p.imag == 0 else [e.real, e.imag]
    return np.column_stack(cols) if cols else np.zeros((len(t), 0))
