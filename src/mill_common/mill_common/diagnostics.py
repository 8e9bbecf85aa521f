"""What the nodes report on /diagnostics (pure; the nodes publish it as
`diagnostic_msgs/DiagnosticArray` once per second of their clock: wall, or sim time).

Each node reports one status: its level (OK, WARN, ERROR, STALE as in
`diagnostic_msgs/DiagnosticStatus`), a one-line message and key-value figures with their
units in the key. The machine side reports faults, ticks, deadline misses (real time) and the
command latency; a controller reports its ticks and saturation share; the contour node its
ticks and the largest contour error; each reports how long it has waited for its inputs
(lockstep: the graph is stalled if this grows).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

__all__ = ["OK", "WARN", "ERROR", "STALE", "Status", "PeriodTally", "PeriodMax", "percentile",
           "machine_status", "controller_status", "contour_status"]

OK, WARN, ERROR, STALE = 0, 1, 2, 3


@dataclass(frozen=True)
class Status:
    name: str  # "<node name>: <what>"
    hardware_id: str
    level: int
    message: str
    values: tuple[tuple[str, str], ...]


class PeriodTally:
    """Ticks (and flagged ticks, e.g. saturated) in total and in the current period."""

    def __init__(self) -> None:
        self.total = self.flagged_total = 0
        self.period = self.flagged_period = 0
        self.last_tick_s: float | None = None  # monotonic time of the last tick

    def add(self, now_s: float, flagged: bool = False) -> None:
        self.total += 1
        self.period += 1
        if flagged:
            self.flagged_total += 1
            self.flagged_period += 1
        self.last_tick_s = now_s

    def close_period(self) -> tuple[int, int]:
        """(ticks, flagged ticks) of the period that ends now; starts the next."""
        out = (self.period, self.flagged_period)
        self.period = self.flagged_period = 0
        return out

    def waiting_s(self, now_s: float) -> float:
        """Seconds since the last tick (0 before the first: nothing is awaited yet)."""
        return 0.0 if self.last_tick_s is None else max(0.0, now_s - self.last_tick_s)


class PeriodMax:
    """The largest value in total and in the current period (0 before any)."""

    def __init__(self) -> None:
        self.total = self.period = 0.0

    def add(self, value: float) -> None:
        if value > self.period:
            self.period = value
            self.total = max(self.total, value)

    def close_period(self) -> float:
        """The largest value of the period that ends now; starts the next."""
        out, self.period = self.period, 0.0
        return out


def percentile(values: Sequence[float], q: float) -> float:
    """The q-quantile (0..1) of values by rank, NaN for none (as the run summary)."""
    if not values:
        return math.nan
    s = sorted(values)
    return s[min(len(s) - 1, int(q * len(s)))]


def _fmt(v: float) -> str:
    return "nan" if not math.isfinite(v) else f"{v:.6g}"


def machine_status(node: str, *, ticks: int, period_ticks: int, faults: Sequence[str],
                   misses: Mapping[str, int], period_misses: Mapping[str, int],
                   latencies_s: Sequence[float], waiting_s: float, realtime: bool,
                   amplifiers_enabled: bool | None = None) -> Status:
    """The machine side's status (latencies_s: the period's command latencies, s)."""
    missed = sum(period_misses.values())
    if faults:
        level, msg = ERROR, "fault: " + ", ".join(faults) + " (machine in its safe state)"
    elif ticks == 0:
        level, msg = OK, "waiting for the graph"
    elif missed:
        level, msg = WARN, f"{missed} command deadline misses in the last period"
    else:
        level, msg = OK, "sampling " + ("in real time" if realtime else "in lockstep")
    values = [("ticks", str(ticks)), ("ticks in period", str(period_ticks)),
              ("faults", ",".join(faults) or "none")]
    values += [(f"deadline misses {a}", str(n)) for a, n in misses.items()]
    values += [("command latency p50 (s)", _fmt(percentile(latencies_s, 0.5))),
               ("command latency p99 (s)", _fmt(percentile(latencies_s, 0.99))),
               ("waiting for commands (s)", _fmt(waiting_s))]
    if amplifiers_enabled is not None:
        values.append(("amplifiers enabled", str(bool(amplifiers_enabled)).lower()))
    return Status(f"{node}: machine side", node, level, msg, tuple(values))


def controller_status(node: str, axis: str, *, ticks: int, period_ticks: int,
                      period_saturated: int, saturated_total: int, waiting_s: float) -> Status:
    """An axis controller's status (saturation share of the period's ticks, %)."""
    share = 100.0 * period_saturated / period_ticks if period_ticks else 0.0
    if ticks == 0:
        level, msg = OK, "waiting for the first measurement and setpoint"
    elif period_saturated:
        level, msg = WARN, f"command saturated in {share:.1f} % of the last period's ticks"
    else:
        level, msg = OK, "tracking"
    values = (("axis", axis), ("ticks", str(ticks)), ("ticks in period", str(period_ticks)),
              ("saturation share in period (%)", _fmt(share)),
              ("saturated ticks", str(saturated_total)),
              ("waiting for inputs (s)", _fmt(waiting_s)))
    return Status(f"{node}: axis {axis} controller", node, level, msg, values)


def contour_status(node: str, *, ticks: int, period_ticks: int, period_max_m: float,
                   max_m: float, cross_coupled: bool, waiting_s: float) -> Status:
    """The contour node's status (the largest contour error magnitude, m, shown in um)."""
    if ticks == 0:
        level, msg = OK, "waiting for the first measurement and setpoint"
    else:
        level, msg = OK, "contour error" + (" and cross-coupling" if cross_coupled else "")
    values = (("ticks", str(ticks)), ("ticks in period", str(period_ticks)),
              ("max contour error in period (um)", _fmt(period_max_m * 1e6)),
              ("max contour error (um)", _fmt(max_m * 1e6)),
              ("cross-coupled", str(cross_coupled).lower()),
              ("waiting for inputs (s)", _fmt(waiting_s)))
    return Status(f"{node}: contour", node, level, msg, values)
