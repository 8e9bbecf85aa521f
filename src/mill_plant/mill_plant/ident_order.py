"""Identification, the order from the data: the smallest model the verification supports.

For every candidate order (1..max_poles poles, 0..poles-1 zeros: strictly proper), a
continuous model is fitted to the identification record's FRF at the excited lines
(`ident_levy`; where that fit has poles in the right half-plane, as an undetermined slow
pole can, the best stable model instead: `stable_fit`), that fit refined as a ZOH-driven
plant responds (`ident_freq_oe`: the exact sampled response, the relative output error)
and scored on the verification record's FRF at the same lines with eq. 2.2
(`fit_percent`, the model's exact sampled response).
Chosen: the candidate with the fewest poles (then zeros) whose verification fit is within
`tolerance` points of the best candidate's.

The frequency-domain verification fit judges every excited line; the time-domain one
(eq. 2.2 on the averaged period) is dominated by the largest, slowest lines, and there a
model that misses an in-band pole by several percent still scores within a tenth of a
point (on the shipped X axis: 99.81 against 99.93 %). A lightly damped mode between the
lines that the experiment placed around it costs a model without it many points, so it is
kept. A slow pole-zero pair below the lowest line (the shipped X's poles times 0.7: a pole
at 0.0066 and a zero at 0.017 rad/s, the lowest line at 0.39) is seen as a degree or two of
phase at the low lines; a fit of G(jw) e^{-jwT/2} (2.6 % off the sampled response at 0.7 x
Nyquist for a plant falling as 1/s) misplaces it, and the in-band pole with it (3 to 5 %
on that axis), which the refinement on the exact sampled response does not.

Units: rad/s; the FRFs in m/V, sampled (ZOH), as `frf_at_lines` measures them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.optimize

from mill_plant.ident_freq_oe import fit_sampled_frf, zoh_freqresp
from mill_plant.ident_frf import fit_percent
from mill_plant.ident_levy import check_order, descending_in_s, fit_tf_frequency
from mill_plant.ident_output_error import LSQ_TOL, POLE_FLOOR_RTOL, StableDenominator

__all__ = ["Candidate", "OrderSearch", "stable_fit", "stable_fit_frequency", "order_search"]

_MIN_MAGNITUDE = 1e-300  # m/V: the floor of |g| in the relative weights 1 / |g|


@dataclass(frozen=True)
class Candidate:
    """One candidate order and its verification fit (eq. 2.2 on the FRF, %)."""

    n_poles: int
    n_zeros: int
    fit_val_freq_percent: float
    num: np.ndarray
    den: np.ndarray


@dataclass(frozen=True)
class OrderSearch:
    """Every candidate (ordered by poles, then zeros) and the chosen one."""

    candidates: tuple[Candidate, ...]
    chosen: Candidate
    best_percent: float
    tolerance: float


def stable_fit_frequency(w: np.ndarray, g: np.ndarray, n_zeros: int, start_poles: np.ndarray,
                         max_nfev: int = 200) -> tuple[np.ndarray, np.ndarray]:
    """The stable continuous num/den (descending powers of s) nearest g(jw) in relative
    error, |g - b/a| / |g| over the lines: Levenberg-Marquardt over a stable denominator
    (`StableDenominator`, started from `start_poles` reflected into the left half-plane),
    the numerator eliminated by least squares (variable projection)."""
    w = np.asarray(w, float)
    g = np.asarray(g, complex)
    start = np.asarray(start_poles, complex)
    w_ref = float(np.sqrt(w.min() * w.max()))
    s = 1j * w / w_ref
    wt = 1.0 / np.maximum(np.abs(g), _MIN_MAGNITUDE)
    vb = s[:, None] ** np.arange(n_zeros + 1)[None, :]
    denominator = StableDenominator(len(start))
    floor = POLE_FLOOR_RTOL * max(float(np.min(np.abs(start))), 1e-9) if len(start) else 1e-6
    bad = np.full(2 * len(w), 1e6)

    def fit(theta: np.ndarray) -> tuple[np.ndarray | None, np.ndarray]:
        """(numerator or None where theta's response is not finite, residual)."""
        a = np.real(np.poly(denominator.poles(theta) / w_ref))  # monic in s / w_ref
        cols = vb * (wt / np.polyval(a, s))[:, None]
        m = np.vstack([cols.real, cols.imag])
        if not np.all(np.isfinite(m)):
            return None, bad
        b = np.linalg.lstsq(m, np.concatenate([(wt * g).real, (wt * g).imag]), rcond=None)[0]
        r = m @ b - np.concatenate([(wt * g).real, (wt * g).imag])
        return b, r

    with np.errstate(all="ignore"):
        theta0 = denominator.from_poles(start, floor)
        sol = scipy.optimize.least_squares(lambda th: fit(th)[1], theta0, method="lm",
                                           x_scale="jac", xtol=LSQ_TOL, ftol=LSQ_TOL,
                                           gtol=LSQ_TOL, max_nfev=max_nfev)
        theta = sol.x if fit(sol.x)[0] is not None else theta0
        b = fit(theta)[0]
    if b is None:  # not even the start is finite
        raise np.linalg.LinAlgError("the stable frequency-domain fit has no finite start")
    poles = denominator.poles(theta)
    num = descending_in_s(b, w_ref)
    den = np.real(np.poly(poles))
    # b is in s' = s / w_ref over a(s') monic in s': in s, den is scaled by w_ref^n
    return num * w_ref ** len(poles), den


def stable_fit(w: np.ndarray, g: np.ndarray, n_poles: int, n_zeros: int
               ) -> tuple[np.ndarray, np.ndarray]:
    """A stable continuous num/den (descending powers of s) fitted to g(jw): Levy and
    Sanathanan-Koerner; where that fit has poles in the right half-plane, the stable model
    nearest the data (`stable_fit_frequency`, started from those poles reflected), or, where
    that search has no finite start, those poles reflected (the magnitude kept)."""
    num, den = fit_tf_frequency(w, g, n_poles, n_zeros)
    poles = np.roots(den)
    if np.all(poles.real < 0):
        return num, den
    poles = np.where(poles.real == 0, -1e-9 * np.maximum(np.abs(poles), 1.0) + 1j * poles.imag,
                     poles)
    try:
        return stable_fit_frequency(w, g, n_zeros, poles)
    except np.linalg.LinAlgError:
        return num, np.real(np.poly(-np.abs(poles.real) + 1j * poles.imag))


def order_search(w: np.ndarray, g_id: np.ndarray, g_val: np.ndarray, dt: float,
                 max_poles: int = 6, tolerance: float = 0.5) -> OrderSearch:
    """Candidates up to `max_poles` poles fitted to the identification FRF `g_id` and scored
    on the verification FRF `g_val` (both sampled, at the lines w rad/s, period dt s)."""
    w = np.asarray(w, float)
    shift = np.exp(0.5j * w * dt)  # the sampled FRF of a ZOH-driven plant: G(jw) e^{-jwT/2}
    gi, gv = np.asarray(g_id, complex), np.asarray(g_val, complex)
    found: list[Candidate] = []
    for n in range(1, max_poles + 1):
        for m in range(n):
            try:
                check_order(n, m, len(w))
                num, den = stable_fit(w, gi * shift, n, m)
                num, den = fit_sampled_frf(w, gi, num, den, dt)
                with np.errstate(all="ignore"):
                    model = zoh_freqresp(num, den, w, dt)
            except (ValueError, np.linalg.LinAlgError):
                continue
            if not np.all(np.isfinite(model)):
                continue
            found.append(Candidate(n, m, fit_percent(gv, model), num, den))
    if not found:
        raise ValueError(f"no model order fits {len(w)} excited lines")
    best = max(c.fit_val_freq_percent for c in found)
    chosen = next(c for c in found if c.fit_val_freq_percent >= best - tolerance)
    return OrderSearch(tuple(found), chosen, best, tolerance)
