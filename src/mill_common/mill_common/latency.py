"""Latency figures of a long real-time run in bounded memory (pure Python).

`Histogram` counts durations in bins of `resolution_s` (1 us) up to `max_s` (0.1 s; longer
ones in one overflow bin, their largest kept exactly), so a run of hours holds 100 001
counts, not one float per tick; `percentile(q)` is the q-quantile by rank, as
`mill_common.diagnostics.percentile` takes it of a sorted list, to within one bin (it gives
the bin's upper edge).
"""

from __future__ import annotations

import math

__all__ = ["Histogram"]


class Histogram:
    """Durations (s) counted in bins of `resolution_s` below `max_s`."""

    def __init__(self, resolution_s: float = 1e-6, max_s: float = 0.1) -> None:
        if not (resolution_s > 0 and max_s > resolution_s):
            raise ValueError("histogram: need resolution > 0 and max > resolution")
        self.resolution_s = resolution_s
        self._per_s = 1.0 / resolution_s
        self._n = math.ceil(max_s / resolution_s)
        self._bins = [0] * (self._n + 1)  # the last one: max_s and above
        self.count = 0
        self.max_s = 0.0  # the largest duration added (exact)

    def add(self, d_s: float) -> None:
        """Count one duration (s); a negative one counts as 0."""
        i = int(d_s * self._per_s)
        self._bins[i if 0 <= i < self._n else (self._n if i >= self._n else 0)] += 1
        self.count += 1
        if d_s > self.max_s:
            self.max_s = d_s

    def percentile(self, q: float) -> float:
        """The q-quantile (0..1) by rank, to the bin's upper edge (s; at most `max_s` of the
        durations added); NaN when nothing was added."""
        if not self.count:
            return math.nan
        rank = min(self.count - 1, int(q * self.count))
        seen = 0
        for i, n in enumerate(self._bins):
            seen += n
            if seen > rank:
                edge = round((i + 1) * self.resolution_s, 12)  # 537e-6, not 0.000536999...
                return self.max_s if i == self._n else min(edge, self.max_s)
        return self.max_s  # not reached: the counts sum to count
