"""The numbers one report page shows, from a run and its metrics (numpy, no matplotlib)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from mill_bag.bagio import RunData
from mill_sim.plots.geometry import (
    NormalErrors,
    PathSamples,
    Plane,
    normal_errors,
    path_samples,
    plane_of,
    polyline_samples,
)
from mill_sim.plots.info import ScenarioInfo, scenario_info
from mill_sim.plots.signal import amplitude_spectrum, nice_factor, sample_rate_hz

__all__ = ["Position", "PageData", "page_data", "UM"]

UM = 1e6


@dataclass(frozen=True)
class Position:
    """One position series against the path: `measured` (the encoders, /joint_states) or
    `true` (the simulator's plant output, /mill/true_position)."""

    key: str  # "measured" | "true"
    label: str  # "measured (encoder)" | "true"
    topic: str
    errors: NormalErrors
    factor: int  # magnification of the in-plane normal error on the path panel
    spectrum: tuple[np.ndarray, np.ndarray]  # (Hz, um) of the contour error in the path frame


@dataclass(frozen=True)
class PageData:
    name: str
    run: RunData
    metrics: dict[str, Any]
    info: ScenarioInfo
    t: np.ndarray  # (N,) s from the first stamp
    spectrum_rate_hz: float  # the plot run's sampling rate (below the loop's when thinned)
    path: PathSamples
    plane: Plane
    size_m: float  # the larger span of the desired path in the plane
    positions: list[Position]  # measured first, then true when the bag has it
    axis_spectra: list[tuple[np.ndarray, np.ndarray]]  # per axis: (Hz, um) of Ex, Ey, Ez

    def position(self, key: str) -> Position | None:
        return next((p for p in self.positions if p.key == key), None)

    @property
    def thinned(self) -> bool:
        """The run holds every m-th tick only (a long offline run's plot copy)."""
        return bool(self.spectrum_rate_hz < 0.99 * self.info.rate_hz)


def page_data(run: RunData, metrics: dict[str, Any]) -> PageData:
    info = scenario_info(run)
    rate = sample_rate_hz(run.stamps_ns)
    if not np.isfinite(rate):
        rate = info.rate_hz
    t = (run.stamps_ns - run.stamps_ns[0]) * 1e-9 if len(run.stamps_ns) else np.zeros(0)
    path = path_samples(info.curve) if info.curve is not None else polyline_samples(run.setpoint)
    plane = plane_of(path.points, path.tangents)
    uv = plane.uv(path.points)
    size = float(np.max(np.ptp(uv, axis=0))) if len(uv) else 0.0
    positions = []
    series = [("measured", "measured (encoder)", "/joint_states", run.measured),
              ("true", "true", "/mill/true_position", run.true_position)]
    for key, label, topic, pos in series:
        if pos is None or not np.any(np.isfinite(pos)):
            continue
        err = normal_errors(pos, path)
        factor = nice_factor(np.linalg.norm(err.in_plane(plane), axis=1), size)
        f, a = amplitude_spectrum(err.path_frame(plane), rate)
        positions.append(Position(key, label, topic, err, factor, (f, a * UM)))
    axis_spectra = []
    for i in range(3):
        f, a = amplitude_spectrum(run.tracking[:, i], rate)
        axis_spectra.append((f, a * UM))
    return PageData(str(metrics.get("scenario", run.name)), run, metrics, info, t, rate, path,
                    plane, size, positions, axis_spectra)
