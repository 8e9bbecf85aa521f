"""The machine side of a tick, without ROS: sample, supervise, hold, watch, write.

`MachineSide` is what `plant_sim` and `axis_driver` do per tick (through `plant_io`) and
what the offline loop steps directly, so both trip and record the same faults:

1. `sample()` reads tick k from the backend (encoders, and the ground truth in simulation);
2. `note_setpoint(k, r)` keeps the setpoint of tick k for the following-error check;
3. `apply(u)` runs the supervisor's checks of tick k (measurement, then each command), puts
   the backend in its safe state on a new fault, writes the (limited, or 0 V) commands and
   advances to tick k+1. It returns the faults latched in tick k, to publish stamped t_k.

Real time adds `realtime_commands` (a command that missed its tick is counted and the newest
one held, as a DAC would; the supervisor's watchdog counts ticks without any command), and
lockstep adds `overdue` (a command missing for `lockstep_timeout_s` trips WATCHDOG). The
lockstep clock of a tick starts when its commands became due: when its sample was read,
or later when the node says its measurement went out (`inputs_due`); never from the previous
tick's commands (a slow read or a fault's acknowledged publication in between would count
against the controllers), and not when the object is made.
Times are seconds of a monotonic clock, passed in (`now_s`): the class reads no clock.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import NamedTuple

from mill_common import contract as c
from mill_common.machine import MachineModel
from mill_plant.backends import Backend, BackendError
from mill_plant.safety import (
    BACKEND,
    WATCHDOG,
    Fault,
    SafetyLimits,
    SafetySupervisor,
    safe_state,
)

__all__ = ["MachineSide", "Sample", "machine_limits"]

Vec3 = tuple[float, float, float]
ZERO3: Vec3 = (0.0, 0.0, 0.0)


def machine_limits(model: MachineModel, following_error_m: float = 0.0,
                   watchdog_ticks: int = 0) -> SafetyLimits:
    """The supervisor's limits: the model's command limits and travel, the same following-
    error limit (m; 0 = off) on every axis, the real-time watchdog (ticks; 0 = off)."""
    fe = following_error_m or None
    return SafetyLimits.from_model(model, (fe, fe, fe) if fe else None, watchdog_ticks)


class Sample(NamedTuple):
    """One tick read from the machine (m); a tuple: made every tick, cheaply."""

    k: int
    t_ns: int
    measured: Vec3
    truth: tuple[Vec3, Vec3] | None  # (true position, disturbance); None on hardware


@dataclass
class Misses:
    """Real-time deadline misses per axis (ticks whose command came late or never)."""

    per_axis: dict[str, int] = field(default_factory=lambda: {a: 0 for a in c.AXES})


class MachineSide:
    """Tick logic of the machine side around a `Backend` and a `SafetySupervisor`."""

    def __init__(self, backend: Backend, limits: SafetyLimits, rate_hz: float, t0_ns: int,
                 n_ticks: int = 0, lockstep_timeout_s: float = 5.0) -> None:
        self.backend = backend
        self.safety = SafetySupervisor(limits)
        self.t0_ns = t0_ns
        self.period_ns = c.period_ns(rate_hz)
        self.n_ticks = n_ticks  # 0 = until stopped
        self.lockstep_timeout_s = lockstep_timeout_s
        self.k = 0  # the tick sampled last (or next to sample before the first sample)
        self.sampled = False  # tick self.k has been read and awaits its commands
        self.done = False
        self.outputs: Vec3 = ZERO3  # V last written to the backend
        self.misses = Misses()
        self.progress_s: float | None = None  # lockstep clock: when the sampled tick's
        # commands became due (None until tick 0 is sampled)
        self._measured: Vec3 | None = None
        self._setpoints: dict[int, Vec3] = {}
        self._held: Vec3 = ZERO3
        self._reported = 0  # faults of self.safety.faults already returned

    # -- the tick -----------------------------------------------------------------------------
    def t_ns(self, k: int) -> int:
        """Stamp of tick k (ns)."""
        return self.t0_ns + k * self.period_ns

    def sample(self, now_s: float = 0.0) -> Sample | None:
        """Read tick self.k (None, and `done`, once n_ticks are sampled)."""
        k = self.k
        if self.n_ticks and k >= self.n_ticks:
            self.done = True
            return None
        try:
            y = self.backend.read_encoders(k)
        except BackendError as exc:
            self._lost(k, "read", exc)
            return None
        self._measured = y
        self.sampled = True
        self.progress_s = now_s  # this tick's commands are due from its sample on
        return Sample(k, self.t_ns(k), y, self.backend.ground_truth(k))

    def inputs_due(self, now_s: float) -> None:
        """The sampled tick's measurement went out at `now_s` (s): its commands are due from
        then (the lockstep watchdog counts from here)."""
        if self.sampled:
            self.progress_s = now_s

    def note_setpoint(self, k: int, position: Vec3) -> None:
        """The setpoint of tick k (m), for the following-error check of that tick."""
        if k >= self.k:
            self._setpoints[k] = position

    def apply(self, commands: Vec3) -> list[Fault]:
        """Check and write the commands of the sampled tick (V); return its new faults."""
        k = self.k
        sup = self.safety
        sup.check_measurement(k, self._measured or ZERO3, self._setpoints.pop(k, None))
        self.outputs = sup.check_commands(commands[0], commands[1], commands[2])
        faults = self.new_faults()  # a new fault puts the backend safe before this write
        try:
            self.backend.write_commands(k, self.outputs)
        except BackendError as exc:
            self._lost(k, "write", exc)
            faults += self.new_faults()
        if self._setpoints:
            for old in [s for s in self._setpoints if s <= k]:
                del self._setpoints[old]
        self.k = k + 1
        self.sampled = False
        return faults

    def _lost(self, k: int, what: str, exc: BackendError) -> None:
        """The hardware is gone: BACKEND fault, and no more ticks (`done`)."""
        self.safety.trip(Fault("", BACKEND, f"backend lost at the {what} of tick {k}: {exc}"))
        self.done = True
        self.sampled = False

    def new_faults(self) -> list[Fault]:
        """Faults latched since the last call; on any, the backend goes to its safe state."""
        if len(self.safety.faults) == self._reported:
            return []
        new = self.safety.faults[self._reported:]
        if new:
            self._reported = len(self.safety.faults)
            safe_state(self.backend)
        return list(new)

    # -- inputs besides the commands ---------------------------------------------------------
    def estop(self, active: bool) -> tuple[int, list[Fault]]:
        """The e-stop input; returns (stamp for its faults: the tick before self.k, faults)."""
        self.safety.estop(active)
        return self.t_ns(max(self.k - 1, 0)), self.new_faults()

    # -- lockstep -----------------------------------------------------------------------------
    def overdue(self, now_s: float, arrived: Iterable[str]) -> list[Fault]:
        """Lockstep watchdog: WATCHDOG for each axis of `c.AXES` not in `arrived` when the
        sampled tick's commands are more than lockstep_timeout_s overdue (counted from when
        they became due: `sample`, `inputs_due`)."""
        if (self.done or not self.sampled or self.progress_s is None
                or self.safety.tripped is not None
                or not now_s - self.progress_s > self.lockstep_timeout_s):
            return []
        got = set(arrived)
        for a in c.AXES:
            if a not in got:
                self.safety.trip(Fault(a, WATCHDOG, f"{a}: no command for tick {self.k} within "
                                                    f"{self.lockstep_timeout_s:g} s (lockstep)"))
        return self.new_faults()

    # -- real time ----------------------------------------------------------------------------
    def realtime_commands(self, latest: Mapping[str, tuple[int, float]],
                          alive: Iterable[str]) -> tuple[Vec3, list[str], list[Fault]]:
        """The commands to apply to the sampled tick in real time.

        `latest` maps an axis to its newest command (stamp ns, V); one not stamped with this
        tick missed its deadline: it is counted and the newest one held (0 V before any).
        `alive`: axes with any command since the last tick (the supervisor's watchdog).
        Returns (commands V, axes on time, watchdog faults).
        """
        tk = self.t_ns(self.k)
        u = []
        on_time = []
        for i, a in enumerate(c.AXES):
            got = latest.get(a)
            if got is not None and got[0] == tk:
                u.append(got[1])
                on_time.append(a)
            else:
                u.append(got[1] if got is not None else self._held[i])
                self.misses.per_axis[a] += 1
        self.safety.end_tick(self.k, alive)  # it watches for commands that stop, not late ones
        self._held = (u[0], u[1], u[2])
        return self._held, on_time, self.new_faults()

    # -- figures -------------------------------------------------------------------------------
    def safe_state_figures(self) -> dict:
        """The backend's enable and brake state and the volts last written to it."""
        return {"amplifiers_enabled": bool(self.backend.amplifiers_enabled),
                "brake_engaged": bool(self.backend.brake_engaged),
                "outputs_v": list(self.outputs)}
