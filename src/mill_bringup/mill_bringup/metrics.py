"""Error figures of a run (from a bag or straight from the offline loop), in micrometres.

- `x`, `y`, `z`: tracking error per axis (setpoint minus encoder reading);
- `contour`: the tangent-line contour-error estimate the controllers used (Ec);
- `true_contour`: distance of the true (pre-disturbance, unquantised) plant position to the
  geometric path, from the simulator's ground truth;
- `saturation_percent`: share of ticks whose command was clamped, per axis.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mill_bringup.bagio import RunData
from mill_common.contract import AXES
from mill_trajectory.paths import Curve

__all__ = ["run_metrics", "SOURCE_RMS_UM"]

UM = 1e6

# Source (thesis chapter 3) RMS errors in um: Ex, Ey, Ez, Ec.
SOURCE_RMS_UM = {
    "thesis_ccpid": (53.29, 34.61, 53.28, 26.24),
    "thesis_hinf": (25.32, 6.60, 28.88, 32.09),
    "thesis_ccpid_disturbed": (146.69, 138.82, 146.7, 108.32),
    "thesis_hinf_disturbed": (42.12, 74.76, 52.13, 69.02),
}


def _rms(v: np.ndarray) -> float:
    v = v[np.isfinite(v)]
    return float(np.sqrt(np.mean(v * v))) * UM if v.size else float("nan")


def _max(v: np.ndarray) -> float:
    v = v[np.isfinite(v)]
    return float(np.max(np.abs(v))) * UM if v.size else float("nan")


def run_metrics(run: RunData, path: Curve | None) -> dict[str, Any]:
    """RMS and max errors (um) and saturation (%) of one run."""
    series = {a: run.tracking[:, i] for i, a in enumerate(AXES)}
    series["contour"] = run.contour_magnitude
    if run.true_position is not None and path is not None:
        ok = np.all(np.isfinite(run.true_position), axis=1)
        d = np.full(len(ok), np.nan)
        d[ok] = path.distance(run.true_position[ok])
        series["true_contour"] = d
    else:
        series["true_contour"] = np.full(len(run.stamps_ns), np.nan)
    return {
        "scenario": run.name,
        "n_ticks": int(len(run.stamps_ns)),
        "rms_um": {k: _rms(v) for k, v in series.items()},
        "max_um": {k: _max(v) for k, v in series.items()},
        "saturation_percent": {
            a: float(100.0 * np.mean(run.saturated[:, i])) if len(run.saturated) else 0.0
            for i, a in enumerate(AXES)},
        "faults": [{"stamp_ns": t, "axis": ax, "code": code, "detail": det}
                   for t, ax, code, det in run.faults],
    }
