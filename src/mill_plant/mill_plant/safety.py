"""The safety supervisor of the axis driver: pure Python, stepped once per tick by the node.

Checks, each latching a `Fault` on the first violation:
  * commands: NaN/inf refused (NAN_COMMAND); finite commands limited to +-limit (not a fault);
  * measurement: soft travel limits on the measured position (TRAVEL_LIMIT) and the per-axis
    following error |setpoint - measured| (FOLLOWING_ERROR); a non-finite position or
    setpoint trips as well (it cannot be shown to be inside the limit);
  * watchdog: no command for an axis in `watchdog_ticks` consecutive ticks (WATCHDOG);
  * e-stop input (ESTOP), latched until `reset()`, which is refused while the input is active.

One tick in the node: `estop(...)` when the input changes (or every tick), `check_measurement`
after reading the encoders, `command_arrived(axis)` / `check_command(axis, u)` for each
command message, `end_tick(k)` before writing the outputs. Every `check_*` returns the
fault it detected, once per (code, axis) until `reset()`, else None; the node publishes a
returned fault, stops the trajectory and calls `safe_state(backend)` (idempotent, so calling
it again for a second fault is harmless). `tripped` is the first fault, never overwritten.
While tripped, `check_command` returns 0 V.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from mill_common.contract import AXES

if TYPE_CHECKING:
    from mill_common.machine import MachineModel
    from mill_plant.backends import Backend

__all__ = [
    "BACKEND",
    "ESTOP",
    "FAULT_CODES",
    "FOLLOWING_ERROR",
    "NAN_COMMAND",
    "TRAVEL_LIMIT",
    "WATCHDOG",
    "Fault",
    "SafetyLimits",
    "SafetySupervisor",
    "safe_state",
]

WATCHDOG = "WATCHDOG"
FOLLOWING_ERROR = "FOLLOWING_ERROR"
TRAVEL_LIMIT = "TRAVEL_LIMIT"
NAN_COMMAND = "NAN_COMMAND"
ESTOP = "ESTOP"
BACKEND = "BACKEND"  # the backend lost its hardware (DAQ link: no reply, lost heartbeat)
FAULT_CODES = (WATCHDOG, FOLLOWING_ERROR, TRAVEL_LIMIT, NAN_COMMAND, ESTOP, BACKEND)

Vec3 = tuple[float, float, float]


def _mm(x: float) -> str:
    return f"{x * 1e3:.4f} mm"


def _um(x: float) -> str:
    return f"{x * 1e6:.2f} um"


def _three(name: str, v: Sequence) -> tuple:
    if len(v) != 3:
        raise ValueError(f"{name}: expected 3 values (x, y, z), got {len(v)}")
    return tuple(v)


@dataclass(frozen=True)
class SafetyLimits:
    """Per-axis limits (x, y, z): V for commands, m for positions; ticks for the watchdog."""

    command_limit_v: Vec3
    following_error_m: tuple[float | None, float | None, float | None] | None
    travel_min_m: Vec3
    travel_max_m: Vec3
    watchdog_ticks: int = 0  # consecutive ticks without a command that trip; 0 = off

    def __post_init__(self) -> None:
        lim = _three("command_limit_v", self.command_limit_v)
        if not all(math.isfinite(v) and v > 0 for v in lim):
            raise ValueError(f"command_limit_v must be finite and > 0, got {lim}")
        if self.following_error_m is not None:
            fe = _three("following_error_m", self.following_error_m)
            if not all(v is None or v > 0 for v in fe):
                raise ValueError(f"following_error_m must be > 0 (or None = off), got {fe}")
        lo = _three("travel_min_m", self.travel_min_m)
        hi = _three("travel_max_m", self.travel_max_m)
        if not all(a < b for a, b in zip(lo, hi)):
            raise ValueError(f"travel_min_m must be below travel_max_m, got {lo} / {hi}")
        if isinstance(self.watchdog_ticks, bool) or not isinstance(self.watchdog_ticks, int) \
                or self.watchdog_ticks < 0:
            raise ValueError(f"watchdog_ticks must be an int >= 0, got {self.watchdog_ticks!r}")

    @classmethod
    def from_model(cls, model: MachineModel,
                   following_error_m: tuple[float | None, float | None, float | None]
                   | None = None, watchdog_ticks: int = 0) -> SafetyLimits:
        """Command limits and travel from the machine model file."""
        ax = [model.axes[a] for a in AXES]
        return cls(tuple(a.command_limit_v for a in ax), following_error_m,  # type: ignore[arg-type]
                   tuple(a.travel_min_m for a in ax), tuple(a.travel_max_m for a in ax),  # type: ignore[arg-type]
                   watchdog_ticks)


@dataclass(frozen=True)
class Fault:
    """A safety trip, as published on /mill/fault."""

    axis: str  # 'x', 'y', 'z', or '' for machine-wide
    code: str  # one of FAULT_CODES
    detail: str  # one human-readable line (mm / um / V)

    def __post_init__(self) -> None:
        if self.code not in FAULT_CODES:
            raise ValueError(f"unknown fault code {self.code!r}; known: {', '.join(FAULT_CODES)}")
        if self.axis not in ("", *AXES):
            raise ValueError(f"fault axis must be one of {AXES} or '', got {self.axis!r}")


class SafetySupervisor:
    """Latching supervisor of commands, measurements, the command watchdog and the e-stop."""

    def __init__(self, limits: SafetyLimits) -> None:
        self.limits = limits
        self._estop_active = False
        self._pending: set[str] = set()
        self._missing = {a: 0 for a in AXES}
        self.faults: list[Fault] = []  # every distinct (code, axis) since reset, in order

    # -- state -------------------------------------------------------------------------------

    @property
    def tripped(self) -> Fault | None:
        """The first fault latched since the last reset (None = ok)."""
        return self.faults[0] if self.faults else None

    @property
    def estop_active(self) -> bool:
        """The e-stop input as last reported."""
        return self._estop_active

    def reset(self) -> bool:
        """Clear the latch and the watchdog counts; refused (False) while the e-stop is active."""
        if self._estop_active:
            return False
        self.faults.clear()
        self._pending.clear()
        self._missing = {a: 0 for a in AXES}
        return True

    def trip(self, fault: Fault) -> Fault | None:
        """Latch a fault detected by the caller (e.g. a lockstep timeout); returns it if this
        (code, axis) is new since the last reset, else None."""
        return self._trip(fault)

    def _trip(self, fault: Fault) -> Fault | None:
        if any(f.code == fault.code and f.axis == fault.axis for f in self.faults):
            return None
        self.faults.append(fault)
        return fault

    @staticmethod
    def _index(axis: str) -> int:
        try:
            return AXES.index(axis)
        except ValueError:
            raise ValueError(f"unknown axis {axis!r}; axes are {', '.join(AXES)}") from None

    # -- checks ------------------------------------------------------------------------------

    def check_command(self, axis: str, u: float) -> tuple[float, Fault | None]:
        """(command to output in V, fault): NaN/inf -> 0 V and NAN_COMMAND; else u limited to
        +-limit. While tripped the output is 0 V."""
        i = self._index(axis)
        lim = self.limits.command_limit_v[i]
        fault = None
        if not math.isfinite(u):
            fault = self._trip(Fault(axis, NAN_COMMAND,
                                     f"{axis} command {u} V refused (limit +-{lim:g} V)"))
            return 0.0, fault
        if self.faults:
            return 0.0, None
        return (-lim if u < -lim else (lim if u > lim else u)), None

    def check_commands(self, u0: float, u1: float, u2: float) -> Vec3:
        """`check_command` of x, y and z in that order (V): the three outputs. (The loop
        calls this every tick: finite commands of an untripped supervisor are only limited.)"""
        if self.faults or not (math.isfinite(u0) and math.isfinite(u1) and math.isfinite(u2)):
            return (self.check_command("x", u0)[0], self.check_command("y", u1)[0],
                    self.check_command("z", u2)[0])
        l0, l1, l2 = self.limits.command_limit_v
        return ((-l0 if u0 < -l0 else (l0 if u0 > l0 else u0)),
                (-l1 if u1 < -l1 else (l1 if u1 > l1 else u1)),
                (-l2 if u2 < -l2 else (l2 if u2 > l2 else u2)))

    def check_measurement(self, k: int, measured: Sequence[float],
                          setpoint: Sequence[float] | None = None) -> Fault | None:
        """Travel limits on the measured position (m), then the following error against the
        setpoint of the same tick (m; None = no setpoint known). Returns the first new fault."""
        lim = self.limits
        y0, y1, y2 = measured[0], measured[1], measured[2]
        lo, hi = lim.travel_min_m, lim.travel_max_m
        if lo[0] <= y0 <= hi[0] and lo[1] <= y1 <= hi[1] and lo[2] <= y2 <= hi[2]:
            fe = lim.following_error_m  # every tick: all within limits, nothing to latch
            if setpoint is None or fe is None:
                return None
            f0, f1, f2 = fe
            if ((f0 is None or abs(setpoint[0] - y0) <= f0)
                    and (f1 is None or abs(setpoint[1] - y1) <= f1)
                    and (f2 is None or abs(setpoint[2] - y2) <= f2)):
                return None
        return self._measurement_faults(k, measured, setpoint)

    def _measurement_faults(self, k: int, measured: Sequence[float],
                            setpoint: Sequence[float] | None) -> Fault | None:
        lim = self.limits
        found: Fault | None = None
        for i, a in enumerate(AXES):
            y, lo, hi = measured[i], lim.travel_min_m[i], lim.travel_max_m[i]
            if not lo <= y <= hi:
                where = f"below travel min {_mm(lo)}" if y < lo else (
                    f"above travel max {_mm(hi)}" if y > hi else "not finite")
                f = self._trip(Fault(a, TRAVEL_LIMIT,
                                     f"{a} position {_mm(y)} {where} at tick {k}"))
                found = found or f
        if setpoint is not None and lim.following_error_m is not None:
            for i, a in enumerate(AXES):
                fe_lim = lim.following_error_m[i]
                if fe_lim is None:
                    continue
                r, y = setpoint[i], measured[i]
                e = abs(r - y)
                if not e <= fe_lim:
                    f = self._trip(Fault(a, FOLLOWING_ERROR,
                                         f"{a} following error {_um(e)} exceeds {_um(fe_lim)} "
                                         f"(setpoint {_mm(r)}, measured {_mm(y)}) at tick {k}"))
                    found = found or f
        return found

    def command_arrived(self, axis: str) -> None:
        """Record that a command for `axis` arrived in the current tick."""
        self._index(axis)
        self._pending.add(axis)

    def end_tick(self, k: int, arrived: Iterable[str] = ()) -> Fault | None:
        """Close tick k for the watchdog: axes with no command this tick (neither in `arrived`
        nor reported by `command_arrived`) count one more consecutive miss, the others restart
        at 0; `watchdog_ticks` consecutive misses trip. Counting starts at construction /
        reset, so an axis that never gets a command trips too."""
        got = self._pending
        for a in arrived:
            self._index(a)
            got.add(a)
        self._pending = set()
        n = self.limits.watchdog_ticks
        found: Fault | None = None
        for a in AXES:
            self._missing[a] = 0 if a in got else self._missing[a] + 1
            if n and self._missing[a] >= n:
                f = self._trip(Fault(a, WATCHDOG, f"{a}: no command for {self._missing[a]} "
                                                  f"consecutive ticks (limit {n}) at tick {k}"))
                found = found or f
        return found

    def missing_ticks(self, axis: str) -> int:
        """Consecutive ticks without a command for `axis` (as of the last `end_tick`)."""
        return self._missing[AXES[self._index(axis)]]

    def estop(self, active: bool) -> Fault | None:
        """Report the e-stop input; active trips ESTOP (latched until `reset()`)."""
        self._estop_active = bool(active)
        if self._estop_active:
            return self._trip(Fault("", ESTOP, "e-stop input active"))
        return None


def safe_state(backend: Backend) -> None:
    """Disable the amplifiers, then engage the brake (the brake even if disabling raised);
    idempotent."""
    try:
        backend.disable_amplifiers()
    finally:
        backend.engage_brake()
