"""The 3x3 frequency response of one experiment exciting every axis on its own lines.

All axes are excited at once, each on harmonics of the common period that no other axis
uses (interleaved lines), so at axis j's lines the input is (nearly) axis j's alone and the
outputs of all axes give column j of the response: G_ij = Y_i / U_j at those lines (m/V).
The other inputs at j's lines are only the holding laws' reaction to what the coupling
moves (second order in the coupling, neglected). `coupling_ratios`: per pair the peak gain
ratio max |G_ij| / max |G_jj| over j's lines (1 on the diagonal): how much of input j
reaches axis i at most, relative to the most it moves its own axis.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from mill_common.contract import AXES
from mill_plant.ident_frf import frf_at_lines, periodic_average

__all__ = ["cross_frf", "coupling_ratios"]


def cross_frf(u: np.ndarray, y: np.ndarray, period_ticks: int, repetitions: int,
              transient_periods: int, lines: Mapping[str, Sequence[int]]
              ) -> dict[tuple[str, str], np.ndarray]:
    """{(i, j): G_ij at axis j's harmonics} from records u (n, 3) V and y (n, 3) m, the
    periods averaged after the transient ones."""
    out: dict[tuple[str, str], np.ndarray] = {}
    for j, a in enumerate(AXES):
        if a not in lines or not len(lines[a]):
            continue
        for i, b in enumerate(AXES):
            avg = periodic_average(u[:, j], y[:, i], period_ticks, repetitions,
                                   transient_periods)
            out[(b, a)] = frf_at_lines(avg.u_avg, avg.y_avg, lines[a]).g
    return out


def coupling_ratios(frf: Mapping[tuple[str, str], np.ndarray]) -> list[list[float]]:
    """3x3 (rows: output axis i, columns: input axis j) max |G_ij| / max |G_jj|; NaN where
    axis j was not excited."""
    out = [[float("nan")] * 3 for _ in AXES]
    for j, a in enumerate(AXES):
        if (a, a) not in frf:
            continue
        own = float(np.max(np.abs(frf[(a, a)])))
        for i, b in enumerate(AXES):
            out[i][j] = 1.0 if i == j else float(np.max(np.abs(frf[(b, a)]))) / own
    return out
