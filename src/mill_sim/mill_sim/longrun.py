"""An offline run of any length in bounded memory: chunks of the loop's log go to the bag,
the error figures and a decimated copy for the plot, then are dropped.

`run_offline(scn, bag_dir)` steps `offline.simulate` with `on_chunk`; each chunk is written
to the bag (`RunBagWriter`: the same bytes as a whole-run write), added to the figures
(`MetricsAccumulator`: the same floats as `run_metrics` for a run of one chunk) and thinned
for the plot (runs above `FULL_TICKS`: every m-th tick, at most `PLOT_POINTS` in all). A run
of any length holds one chunk (`offline.CHUNK_TICKS`) at a time, besides the scenario's
sampled motion (a part program's run keeps every tick for its part figures).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from mill_bag.bagio import RunData
from mill_bag.runbag import RunBagWriter
from mill_sim.metrics import MetricsAccumulator
from mill_sim.scenario import Scenario, stored_text

__all__ = ["PLOT_POINTS", "OfflineRun", "run_offline"]

PLOT_POINTS = 50_000  # a PNG shows no more; 50k ticks of RunData are about 12 MB
FULL_TICKS = 1_000_000  # runs up to this long keep every tick (about 250 MB) for the report


class _Thinned:
    """Every `step`-th tick of a run given in chunks, as one RunData at the end."""

    def __init__(self, n_ticks: int, keep_all: bool) -> None:
        self.step = 1 if keep_all else max(1, math.ceil(n_ticks / PLOT_POINTS))
        self.parts: list[RunData] = []
        self.start = 0

    def add(self, run: RunData) -> None:
        n = len(run.stamps_ns)
        keep = np.nonzero((np.arange(self.start, self.start + n) % self.step) == 0)[0]
        self.start += n
        arrays: dict[str, Any] = {f.name: v[keep] for f in dataclasses.fields(RunData)
                                  if isinstance(v := getattr(run, f.name), np.ndarray)}
        self.parts.append(dataclasses.replace(run, **arrays))

    def run(self) -> RunData:
        first = self.parts[0]
        out: dict[str, Any] = {}
        for f in dataclasses.fields(RunData):
            vals = [getattr(p, f.name) for p in self.parts]
            if isinstance(vals[0], np.ndarray):
                out[f.name] = np.concatenate(vals)
            elif f.name == "faults":
                out[f.name] = [x for v in vals for x in v]
            else:
                out[f.name] = getattr(first, f.name)
        return RunData(**out)


@dataclasses.dataclass
class OfflineRun:
    """What an offline run leaves besides its bag."""

    metrics: dict[str, Any]  # run_metrics' figures of the whole run
    plot_run: RunData  # the whole run, or above FULL_TICKS thinned to PLOT_POINTS ticks
    elapsed_s: float  # the loop's wall time, bag writing included (s)
    log: Any  # the loop's last chunk (TickLog: its safe state, ...)


def run_offline(scn: Scenario, bag_dir: Any,
                progress: Callable[[int, int], None] | None = None,
                chunk_ticks: int | None = None) -> OfflineRun:
    """Run `scn` offline into the bag directory `bag_dir` (which must not exist)."""
    from mill_sim.offline import CHUNK_TICKS, simulate

    figures = MetricsAccumulator(scn.path)
    # part programs keep every tick: their figures (spectrum, fits) need the whole run
    keep_all = scn.n_ticks <= FULL_TICKS or getattr(scn, "program", None) is not None
    thin = _Thinned(scn.n_ticks, keep_all)
    with RunBagWriter(bag_dir, scn.t0_ns, stored_text(scn), scn.cross_coupled, True) as bag:
        def chunk(log: Any) -> None:
            run = log.to_run_data()
            bag.write(run)
            figures.add(run)
            thin.add(run)

        last = simulate(scn, progress, on_chunk=chunk, chunk_ticks=chunk_ticks or CHUNK_TICKS)
    return OfflineRun(figures.result(), thin.run(), last.elapsed_s, last)
