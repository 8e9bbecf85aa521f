"""Sample a path with per-segment S-curves at the control rate (SI units: m, s)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from mill_common.gcpause import gc_paused
from mill_common.memory import check_memory

from .paths import Curve
from .scurve import ScurveLimits, plan_scurve

_AXES = ("x", "y", "z")
# bytes per tick that sample_path holds at its peak: the 13 columns of the result, the times,
# the segment index and one segment's temporaries (an upper estimate)
SAMPLE_BYTES_PER_TICK = 24 * 8
# A sample within this time [s] of a segment boundary counts as being on it (float rounding).
_BOUNDARY_TOL_S = 1e-12


@dataclass(frozen=True)
class SampledTrajectory:
    """Samples at t_k = k / rate_hz, k = 0..n_ticks-1.

    ``position`` [m], ``velocity`` [m/s], ``acceleration`` [m/s^2], ``tangent`` [unit]: (N, 3);
    ``path_speed`` [m/s]: (N,); ``duration`` [s] is the motion time (excluding the rest hold);
    ``peaks[axis]`` = {'velocity': max |v| [m/s], 'acceleration': max |a| [m/s^2]}.
    """

    rate_hz: float
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    tangent: np.ndarray
    path_speed: np.ndarray
    duration: float
    peaks: dict[str, dict[str, float]]
    n_ticks: int


def sample_path(
    path: Curve, limits: ScurveLimits, rate_hz: float, extra_ticks: int = 0
) -> SampledTrajectory:
    """Sample ``path`` at ``rate_hz`` [Hz], one rest-to-rest S-curve per segment.

    N = ceil(duration * rate_hz) + 1 + extra_ticks samples; the tail holds the end point at
    rest. At a segment boundary the tangent is that of the segment about to be traversed.
    """
    rate_hz = float(rate_hz)
    if not math.isfinite(rate_hz) or rate_hz <= 0.0:
        raise ValueError(f"sampler: rate_hz must be finite and > 0, got {rate_hz!r}")
    if int(extra_ticks) != extra_ticks or extra_ticks < 0:
        raise ValueError(f"sampler: extra_ticks must be an integer >= 0, got {extra_ticks!r}")
    segments = path.segments()
    if not segments:
        raise ValueError("sampler: path has no segments")
    profiles = [plan_scurve(seg.length, limits) for seg in segments]
    starts = np.concatenate([[0.0], np.cumsum([p.duration for p in profiles])])
    duration = float(starts[-1])
    # the tables' size before they are made (a node started by hand has no tick ceiling)
    check_memory((duration * rate_hz + 1 + extra_ticks) * SAMPLE_BYTES_PER_TICK,
                 f"sampling the path: {duration * rate_hz + 1 + extra_ticks:.3g} ticks")
    n = math.ceil(duration * rate_hz) + 1 + int(extra_ticks)
    t = np.arange(n, dtype=float) / rate_hz

    # Segment index per sample: at a boundary exactly, the next segment (local time 0).
    idx = np.searchsorted(starts, t + _BOUNDARY_TOL_S, side="right") - 1
    idx = np.clip(idx, 0, len(segments) - 1)
    pos = np.empty((n, 3))
    vel = np.empty((n, 3))
    acc = np.empty((n, 3))
    tan = np.empty((n, 3))
    speed = np.empty(n)
    # idx does not decrease with t: segment i's samples are one slice (no mask per segment,
    # which took segments x samples operations)
    edges = np.searchsorted(idx, np.arange(len(segments) + 1), side="left")
    for i, (seg, prof) in enumerate(zip(segments, profiles, strict=True)):
        mask = slice(int(edges[i]), int(edges[i + 1]))
        if edges[i] == edges[i + 1]:
            continue
        local = t[mask] - starts[i]
        local[local >= prof.duration - _BOUNDARY_TOL_S] = prof.duration  # exactly at rest
        s, sd, sdd, _ = prof.evaluate(local)
        p, dp, ddp = seg.evaluate(s)
        pos[mask] = p
        tan[mask] = dp
        vel[mask] = dp * sd[:, None]
        acc[mask] = dp * sdd[:, None] + ddp * (sd**2)[:, None]
        speed[mask] = sd
    for arr in (pos, vel, acc, tan, speed):
        arr.setflags(write=False)
    peaks = {
        ax: {
            "velocity": float(np.max(np.abs(vel[:, i]))),
            "acceleration": float(np.max(np.abs(acc[:, i]))),
        }
        for i, ax in enumerate(_AXES)
    }
    return SampledTrajectory(rate_hz, pos, vel, acc, tan, speed, duration, peaks, n)


class TrajectoryTable:
    """O(1) per-tick lookup of a SampledTrajectory as Python float 3-tuples.

    A trajectory that samples itself lazily (`streaming.ProgramTrajectory`: it has its own
    `setpoint(k)`) is passed through: its chunks are evaluated as the ticks ask for them.
    Otherwise the tuples are made one chunk of `chunk_ticks` at a time (a whole run's would
    take about 400 bytes per tick), so the lookup's memory is bounded whatever the run's
    length.
    """

    def __init__(self, traj: SampledTrajectory | Any, chunk_ticks: int = 1 << 15) -> None:
        self.traj = traj
        self.n_ticks = traj.n_ticks
        self.rate_hz = traj.rate_hz
        lazy = getattr(traj, "setpoint", None)
        if lazy is not None:
            self.setpoint = lazy  # type: ignore[method-assign]
            return
        self.chunk_ticks = max(1, chunk_ticks)
        self._start = -1
        self._rows: list[tuple[tuple[float, float, float], ...]] = []
        self._last = self._chunk(self.n_ticks - 1, 1)[0]

    def _chunk(self, k0: int, n: int) -> list[tuple[tuple[float, float, float], ...]]:
        t = self.traj
        cols = (t.position[k0:k0 + n], t.velocity[k0:k0 + n], t.acceleration[k0:k0 + n],
                t.tangent[k0:k0 + n])
        # many small tuples: pausing the cyclic GC makes this several times faster
        with gc_paused():
            return list(zip(*(map(tuple, c.tolist()) for c in cols), strict=True))

    def __len__(self) -> int:
        return self.n_ticks

    def setpoint(self, k: int) -> tuple[tuple[float, float, float], ...]:
        """Return (position [m], velocity [m/s], acceleration [m/s^2], tangent) at tick k >= 0.

        For k >= n_ticks the final (at rest) sample is returned.
        """
        i = k - self._start
        if 0 <= i < len(self._rows) and k >= 0:
            return self._rows[i]
        if k < 0:
            raise ValueError(f"trajectory: tick index must be >= 0, got {k}")
        if k >= self.n_ticks:
            return self._last
        self._start = k - k % self.chunk_ticks
        self._rows = self._chunk(self._start, min(self.chunk_ticks, self.n_ticks - self._start))
        return self._rows[k - self._start]


def check_travel(traj: SampledTrajectory, lower: Sequence[float], upper: Sequence[float]) -> None:
    """Raise ValueError if any sample leaves [lower, upper] [m] on any axis (message in mm)."""
    lo = np.asarray(lower, dtype=float).reshape(-1)
    hi = np.asarray(upper, dtype=float).reshape(-1)
    if lo.shape != (3,) or hi.shape != (3,):
        raise ValueError("check_travel: lower and upper must be 3-vectors")
    pmin = traj.position.min(axis=0)
    pmax = traj.position.max(axis=0)
    for i, ax in enumerate(_AXES):
        if pmin[i] < lo[i]:
            raise ValueError(
                f"path leaves the travel limits: {ax} reaches {pmin[i] * 1e3:.3f} mm "
                f"< {lo[i] * 1e3:.3f} mm"
            )
        if pmax[i] > hi[i]:
            raise ValueError(
                f"path leaves the travel limits: {ax} reaches {pmax[i] * 1e3:.3f} mm "
                f"> {hi[i] * 1e3:.3f} mm"
            )
