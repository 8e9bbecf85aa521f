"""Identification, the order from the data: the smallest model the verification supports.

For every candidate order (1..max_poles poles, 0..poles-1 zeros: strictly proper), a
continuous model is fitted to the identification record's FRF at the excited lines
(`ident_levy`; poles in the right half-plane reflected, so every candidate is stable), that
fit refined as a ZOH-driven plant responds (`ident_freq_oe`: the exact sampled response,
the relative output error) and scored on the verification record's FRF at the same lines
with eq. 2.2 (`fit_percent`, the model's exact sampled response).
Chosen: the candidate with the fewest poles (then zeros) whose verification fit is within
`tolerance` points of the best candidate's.

The frequency-domain verification fit judges every excited line; the time-domain one
(eq. 2.2 on the averaged period) is dominated by the largest, slowest lines, and there a
model that misses an in-band pole by several percent still scores within a tenth of a
point (on the shipped X axis: 99.81 against 99.93 %). A lightly damped mode between the
lines that the experiment placed around it costs a model without it many points, so it is
kept. A slow pole-zero pair below the lowest line (the shipped X's poles times 0.7: a pole
at 0.0066 and a zero at 0.017 rad/s, the lowest line at 0.39) is seen as a degree or two of
phase at the low lines: the Levy fit alone placed it unstable (reflected), and the
candidate without it, its in-band pole moved by 7 % to take that phase, scored best.

Units: rad/s; the FRFs in m/V, sampled (ZOH), as `frf_at_lines` measures them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mill_plant.ident_freq_oe import fit_sampled_frf, zoh_freqresp
from mill_plant.ident_frf import fit_percent
from mill_plant.ident_levy import check_order, fit_tf_frequency

__all__ = ["Candidate", "OrderSearch", "stable_fit", "order_search"]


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


def stable_fit(w: np.ndarray, g: np.ndarray, n_poles: int, n_zeros: int
               ) -> tuple[np.ndarray, np.ndarray]:
    """A stable continuous num/den (descending powers of s) fitted to g(jw): Levy and
    Sanathanan-Koerner, right-half-plane poles reflected (the magnitude kept, the phase
    not: such a candidate scores what it is worth)."""
    num, den = fit_tf_frequency(w, g, n_poles, n_zeros)
    poles = np.roots(den)
    if np.all(poles.real < 0):
        return num, den
    poles = -np.abs(poles.real) + 1j * poles.imag
    poles = np.where(poles.real == 0, -1e-9 * np.maximum(np.abs(poles), 1.0) + 1j * poles.imag,
                     poles)
    return num, np.real(np.poly(poles))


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
