"""A planned program sampled lazily at the control rate (SI units: m, s).

`ProgramTrajectory` holds the plan (pieces and phase table: memory in proportion to the
program, not to its duration) and evaluates setpoints a chunk of ticks at a time with numpy;
only the current chunk is kept, so a long program's memory does not grow as it runs.
It offers the per-tick `setpoint(k)` of `sampler.TrajectoryTable` and `sample(ticks)` for
whole arrays (tests, metrics, the gate's tangents).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from mill_common.gcpause import gc_paused

from .gcode import Program
from .pieces import MotionLimits, Pieces, build_pieces
from .speedplan import SpeedPlan, plan_speeds

__all__ = ["ProgramTrajectory", "plan_program", "CHUNK_TICKS"]

CHUNK_TICKS = 4096  # ticks evaluated at once by setpoint(k)
_AXES = ("x", "y", "z")
Row = tuple[tuple[float, float, float], ...]


class _Column:
    """One setpoint quantity over all ticks, evaluated only where indexed (gate tangents)."""

    def __init__(self, traj: ProgramTrajectory, which: int) -> None:
        self._traj, self._which = traj, which

    def __len__(self) -> int:
        return self._traj.n_ticks

    def __getitem__(self, ticks) -> np.ndarray:
        return self._traj.sample(np.asarray(ticks))[self._which]


class ProgramTrajectory:
    """Setpoints of a planned program at t_k = k / rate_hz, k = 0..n_ticks-1.

    ``duration`` [s] is the motion time; ``n_ticks = ceil(duration * rate) + 1 + extra``
    (the tail holds the end point at rest); ``warnings`` the planner's (clipped feeds).
    """

    def __init__(self, program: Program, pieces: Pieces, plan: SpeedPlan, rate_hz: float,
                 extra_ticks: int = 0) -> None:
        rate_hz = float(rate_hz)
        if not math.isfinite(rate_hz) or rate_hz <= 0.0:
            raise ValueError(f"planner: rate_hz must be finite and > 0, got {rate_hz!r}")
        if int(extra_ticks) != extra_ticks or extra_ticks < 0:
            raise ValueError(f"planner: extra_ticks must be an integer >= 0, got {extra_ticks!r}")
        self.program = program
        self.rate_hz = rate_hz
        self.plan = plan
        self.duration = plan.duration
        if not math.isfinite(plan.duration * rate_hz):
            raise ValueError(f"planner: {program.name}: the motion lasts beyond a double "
                             "(the limits are too small)")
        self.n_ticks = math.ceil(plan.duration * rate_hz) + 1 + int(extra_ticks)
        self.warnings = list(pieces.warnings)
        self.lines = np.array(pieces.line, dtype=int)
        self._c = np.array(pieces.c).reshape(-1, 3)
        self._e1 = np.array(pieces.e1).reshape(-1, 3)
        self._e2 = np.array(pieces.e2).reshape(-1, 3)
        self._u = np.array(pieces.u).reshape(-1, 3)
        self._r = np.array(pieces.radius)
        self._w = np.array(pieces.omega)
        self._len = np.array(pieces.length)
        self.tangent = _Column(self, 3)
        self._chunk_start = -1
        self._rows: list[Row] = []
        self._last: Row = self._rows_of(np.array([self.n_ticks - 1]))[0]

    def __len__(self) -> int:
        return self.n_ticks

    @property
    def n_pieces(self) -> int:
        return len(self._len)

    def path_state(self, t: np.ndarray) -> tuple[np.ndarray, ...]:
        """(piece index, s [m], v [m/s], a [m/s^2], jerk [m/s^3]) along the pieces at times t."""
        p = self.plan
        t = np.clip(np.asarray(t, dtype=float).reshape(-1), 0.0, p.duration)
        k = np.clip(np.searchsorted(p.t, t, side="right") - 1, 0, len(p.t) - 1)
        dt = t - p.t[k]
        jk = p.j[k]
        s = p.s[k] + dt * (p.v[k] + dt * (0.5 * p.a[k] + dt * jk / 6.0))
        v = p.v[k] + dt * (p.a[k] + 0.5 * dt * jk)
        a = p.a[k] + dt * jk
        piece = p.piece[k]
        end = t >= p.duration
        s = np.clip(np.where(end, self._len[piece], s), 0.0, self._len[piece])
        v = np.where(end, 0.0, np.maximum(v, 0.0))
        a = np.where(end, 0.0, a)
        return piece, s, v, a, np.where(end, 0.0, jk)

    def geometry(self, piece: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, ...]:
        """(p [m], dp/ds [unit], d2p/ds2 [1/m]) of the pieces at local arc lengths s."""
        r, w = self._r[piece][:, None], self._w[piece][:, None]
        th = w * s[:, None]
        c, sn = np.cos(th), np.sin(th)
        e1, e2, u = self._e1[piece], self._e2[piece], self._u[piece]
        radial = c * e1 + sn * e2
        p = self._c[piece] + r * radial + s[:, None] * u
        dp = r * w * (-sn * e1 + c * e2) + u
        ddp = -r * w * w * radial
        return p, dp, ddp

    def sample(self, ticks: np.ndarray) -> tuple[np.ndarray, ...]:
        """(position, velocity, acceleration, tangent, path speed) at ticks (arrays)."""
        t = np.asarray(ticks, dtype=float).reshape(-1) / self.rate_hz
        piece, s, v, a, _ = self.path_state(t)
        p, dp, ddp = self.geometry(piece, s)
        vel = dp * v[:, None]
        acc = dp * a[:, None] + ddp * (v * v)[:, None]
        return p, vel, acc, dp, v

    def _rows_of(self, ticks: np.ndarray) -> list[Row]:
        p, vel, acc, tan, _ = self.sample(ticks)
        # thousands of small tuples: the cyclic GC paused meanwhile (as TrajectoryTable does)
        with gc_paused():
            return list(zip(*(map(tuple, x.tolist()) for x in (p, vel, acc, tan))))

    def setpoint(self, k: int) -> Row:
        """(position [m], velocity [m/s], acceleration [m/s^2], tangent) at tick k >= 0."""
        if k < 0:
            raise ValueError(f"trajectory: tick index must be >= 0, got {k}")
        if k >= self.n_ticks:
            return self._last
        i = k - self._chunk_start
        if self._chunk_start < 0 or not 0 <= i < len(self._rows):
            self._chunk_start = k
            self._rows = []  # free the old chunk first: one chunk in memory at a time
            stop = min(k + CHUNK_TICKS, self.n_ticks)
            self._rows = self._rows_of(np.arange(k, stop))
            i = 0
        return self._rows[i]

    def piece_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Lowest and highest point [m] of each piece per axis, (n, 3) each: exact, from the
        ends and the turning points of p_i(s) = c_i + A cos(w s - phi) + u_i s (a line,
        arc or helix coordinate), whatever the number of turns."""
        c, r, w, length = self._c, self._r[:, None], self._w[:, None], self._len[:, None]
        amp = r * np.hypot(self._e1, self._e2)  # A per axis
        phase = np.arctan2(self._e2, self._e1)  # e1 cos(t) + e2 sin(t) = |.| cos(t - phase)

        def at(s: np.ndarray) -> np.ndarray:
            return c + amp * np.cos(w * s - phase) + self._u * s

        lo = np.minimum(at(np.zeros_like(length)), at(length))
        hi = np.maximum(at(np.zeros_like(length)), at(length))
        with np.errstate(divide="ignore", invalid="ignore"):
            kappa = self._u / (amp * w)  # p' = 0 where sin(w s - phase) = kappa
        turning = (amp * w != 0.0) & (np.abs(kappa) <= 1.0)
        base = np.arcsin(np.clip(np.where(turning, kappa, 0.0), -1.0, 1.0))
        theta_lo = np.minimum(0.0, w * length)
        theta_hi = np.maximum(0.0, w * length)
        for root in (base, math.pi - base):  # w s - phase = root + 2 pi k
            for pick in (np.ceil, np.floor):  # the first and the last such turning point
                edge = theta_lo if pick is np.ceil else theta_hi
                k = pick((edge - phase - root) / (2.0 * math.pi))
                theta = phase + root + 2.0 * math.pi * k
                ok = turning & (theta >= theta_lo) & (theta <= theta_hi)
                with np.errstate(divide="ignore", invalid="ignore"):
                    s = np.where(ok, theta / np.where(w != 0.0, w, 1.0), 0.0)
                v = at(s)
                lo = np.where(ok, np.minimum(lo, v), lo)
                hi = np.where(ok, np.maximum(hi, v), hi)
        return lo, hi

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Lowest and highest point [m] per axis of the planned path (exact)."""
        lo, hi = self.piece_bounds()
        return lo.min(axis=0), hi.max(axis=0)

    def check_travel(self, lower: Sequence[float], upper: Sequence[float]) -> None:
        """Raise ValueError naming the program line if the planned path leaves [lower, upper]."""
        lo_lim, hi_lim = np.asarray(lower, float), np.asarray(upper, float)
        lo, hi = self.piece_bounds()
        for i, ax in enumerate(_AXES):
            for reach, bad, word, limit in ((lo[:, i], lo[:, i] < lo_lim[i], "<", lo_lim[i]),
                                            (hi[:, i], hi[:, i] > hi_lim[i], ">", hi_lim[i])):
                if bad.any():
                    first = int(np.argmax(bad))  # the first piece that passes the limit
                    value = reach.min() if word == "<" else reach.max()
                    raise ValueError(f"{self.program.name}:{int(self.lines[first])}: motion "
                                     f"leaves the travel limits: {ax} reaches "
                                     f"{value * 1e3:.3f} mm {word} {limit * 1e3:.3f} mm")


def plan_program(program: Program, limits: MotionLimits, rate_hz: float,
                 extra_ticks: int = 0) -> ProgramTrajectory:
    """Plan the whole program as one jerk-limited motion (see `pieces`, `speedplan`)."""
    if not program.moves:
        raise ValueError(f"{program.name}: the program has no motion")
    pieces = build_pieces(program, limits)
    if not len(pieces):
        raise ValueError(f"{program.name}: the program has no motion")
    return ProgramTrajectory(program, pieces, plan_speeds(pieces, limits), rate_hz, extra_ticks)
