"""Error figures of a run (from a bag or straight from the offline loop), in micrometres.

- `x`, `y`, `z`: tracking error per axis (setpoint minus encoder reading);
- `contour`: the tangent-line contour-error estimate the controllers used (Ec);
- `true_contour`: distance of the true (pre-disturbance, unquantised) plant position to the
  geometric path, from the simulator's ground truth;
- `measured_contour`: distance of the measured position (the encoder reading, disturbance
  included: what the controllers and the source judge) to the geometric path; unlike the
  tangent-line Ec it cannot be lowered by lagging along a curved path;
- `saturation_percent`: share of ticks whose command was clamped, per axis.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mill_bag.bagio import RunData
from mill_common.contract import AXES
from mill_trajectory.paths import Curve

__all__ = ["MetricsAccumulator", "run_metrics", "SOURCE_RMS_UM"]

UM = 1e6

# Source (thesis chapter 3) RMS errors in um: Ex, Ey, Ez, Ec.
SOURCE_RMS_UM = {
    "thesis_ccpid": (53.29, 34.61, 53.28, 26.24),
    "thesis_hinf": (25.32, 6.60, 28.88, 32.09),
    "thesis_ccpid_disturbed": (146.69, 138.82, 146.7, 108.32),
    "thesis_hinf_disturbed": (42.12, 74.76, 52.13, 69.02),
}


class MetricsAccumulator:
    """`run_metrics` over a run given in consecutive chunks (bounded memory for long runs):
    per series the sum of squares, count and max of the finite values, per axis the
    saturated ticks. One chunk gives exactly `run_metrics`' floats."""

    def __init__(self, path: Curve | None) -> None:
        self.path = path
        self.name = ""
        self.n = 0
        self._sq: dict[str, float] = {}
        self._count: dict[str, int] = {}
        self._max: dict[str, float] = {}
        self._sat = np.zeros(len(AXES))
        self.faults: list[tuple[int, str, str, str]] = []

    def _series(self, run: RunData) -> dict[str, np.ndarray]:
        series = {a: run.tracking[:, i] for i, a in enumerate(AXES)}
        series["contour"] = run.contour_magnitude
        n = len(run.stamps_ns)
        series["true_contour"] = self._path_distance(run.true_position, n)
        series["measured_contour"] = self._path_distance(run.measured, n)
        return series

    def _path_distance(self, points: np.ndarray | None, n: int) -> np.ndarray:
        """Distance [m] of each finite row of `points` (N, 3) to the path, NaN elsewhere;
        n NaNs without a path or points."""
        if self.path is None or points is None or not len(points):
            return np.full(n, np.nan)
        ok = np.all(np.isfinite(points), axis=1)
        d = np.full(len(ok), np.nan)
        d[ok] = self.path.distance(points[ok])
        return d

    def add(self, run: RunData) -> None:
        """The next chunk of the run (ticks after those added before)."""
        self.name = run.name
        self.n += len(run.stamps_ns)
        for k, v in self._series(run).items():
            v = v[np.isfinite(v)]
            self._sq[k] = self._sq.get(k, 0.0) + float(np.sum(v * v))
            self._count[k] = self._count.get(k, 0) + int(v.size)
            if v.size:
                self._max[k] = max(self._max.get(k, 0.0), float(np.max(np.abs(v))))
        if len(run.saturated):
            self._sat += np.sum(run.saturated, axis=0)
        self.faults += list(run.faults)

    def result(self) -> dict[str, Any]:
        keys = list(self._sq)
        nan = float("nan")
        return {
            "scenario": self.name,
            "n_ticks": self.n,
            "rms_um": {k: float(np.sqrt(self._sq[k] / self._count[k])) * UM
                       if self._count[k] else nan for k in keys},
            "max_um": {k: self._max[k] * UM if self._count[k] else nan for k in keys},
            "saturation_percent": {a: float(100.0 * self._sat[i] / self.n) if self.n else 0.0
                                   for i, a in enumerate(AXES)},
            "faults": [{"stamp_ns": t, "axis": ax, "code": code, "detail": det}
                       for t, ax, code, det in self.faults],
        }


def run_metrics(run: RunData, path: Curve | None) -> dict[str, Any]:
    """RMS and max errors (um) and saturation (%) of one run."""
    acc = MetricsAccumulator(path)
    acc.add(run)
    return acc.result()
