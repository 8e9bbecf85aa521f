"""What the path viewer shows (pure): the desired path's points and the actual path's
decimation to a viewer rate.

`path_viewer` (the node) publishes both as `nav_msgs/Path` in frame `machine`: the desired
path once (latched) from the scenario the plant publishes, the measured positions decimated
to `actual_hz` of the run's own time (sim time in lockstep), so Foxglove's 3D panel and
RViz's Path display show the cut as it goes.
"""

from __future__ import annotations

import numpy as np

from mill_common import contract as c
from mill_sim.scenario import Scenario

__all__ = ["desired_points", "Decimator", "MAX_ACTUAL_POSES"]

MAX_ACTUAL_POSES = 20_000  # the actual path keeps this many newest poses (about 17 min at 20 Hz)


def desired_points(scn: Scenario, max_points: int = 2000) -> np.ndarray:
    """(n, 3) points along the scenario's geometric path (m), evenly spaced in arc length."""
    n = max(2, min(max_points, int(scn.path.length / 1e-6) + 2))  # no closer than 1 um
    s = np.linspace(0.0, scn.path.length, n)
    return np.asarray(scn.path.evaluate(s)[0], dtype=float)


class Decimator:
    """Keeps one tick in every `round(rate_hz / out_hz)` (ticks k = 0, m, 2m, ...)."""

    def __init__(self, rate_hz: float, t0_ns: int, out_hz: float = 20.0) -> None:
        if not (rate_hz > 0 and out_hz > 0):
            raise ValueError("rate_hz and out_hz must be > 0")
        self.every = max(1, round(rate_hz / out_hz))
        self.t0_ns = t0_ns
        self.period_ns = c.period_ns(rate_hz)

    def keep(self, t_ns: int) -> bool:
        """True for the stamps of the kept ticks."""
        k, rem = divmod(t_ns - self.t0_ns, self.period_ns)
        return rem == 0 and k >= 0 and k % self.every == 0
