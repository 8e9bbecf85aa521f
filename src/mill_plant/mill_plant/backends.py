"""Hardware backends for the axis driver: the interface, the simulator backend, a registry.

The `axis_driver` lifecycle node talks to the machine only through a `Backend`, chosen by
name (parameter `backend`, see `make_backend`). The simulator is one backend (`"sim"`); a
real machine gets its own class implementing the same methods.

Writing a backend for a real machine
------------------------------------
The source machine used NI DAQ cards: one analog output per axis to the servo amplifiers
(+-10 V), quadrature / interpolated encoder inputs, and digital outputs for amplifier enable
and the brake. A backend for such hardware must guarantee:

Units and values
    Encoders in metres (machine frame, REP 103), commands in volts at the amplifier input,
    axis order `mill_common.contract.AXES` = (x, y, z). `read_encoders` returns floats in
    metres already scaled by the encoder resolution (counts * resolution); no filtering.

Timing
    The node calls, once per tick k and in this order, `read_encoders(k)` (sampled as close
    to t_k as the hardware allows: latch all three counters together) and then
    `write_commands(k, volts)`. The written voltages are held until the next write
    (zero-order hold, like a DAC); a missed write keeps the previous value on the outputs,
    and it is the supervisor's watchdog, not the backend, that reacts to that.
    The backend must not clamp silently beyond the hardware's own range; the supervisor
    (`mill_plant.safety`) limits commands and refuses NaN/inf before they get here.

Lifecycle (node transition -> backend calls)
    configure -> `open(config)`; activate -> `enable_amplifiers()` then `release_brake()`
    (the axis is under servo control before the brake lets go; the order matters for a
    gravity-loaded axis); deactivate and any safety trip -> `disable_amplifiers()` then
    `engage_brake()` (`mill_plant.safety.safe_state`); cleanup / shutdown -> `close()`.

Fail-safe defaults
    After `open` the amplifiers are disabled and the brake engaged, whatever state the
    hardware was left in. Any exception inside a backend method must leave (or put) the
    machine in that state before it propagates; `close` does the same before releasing
    the hardware. The enable / brake methods are idempotent (calling them twice is fine),
    and `amplifiers_enabled` / `brake_engaged` report the state last commanded (read back
    from the hardware where it can report it). Wire the digital outputs so that a dead
    card or a cut cable means "amplifiers disabled, brake engaged" (active-high enable,
    brake released only while energised); software cannot make up for a wiring that fails
    unsafe.

To add a backend, subclass `Backend` and add it (or a factory) to `BACKENDS` under a new
name. `udp` (`mill_plant.udp_backend`) reaches the machine through a datagram protocol, e.g.
the DAQ emulator process (`mill_plant.daq_emulator`); it raises `BackendError` when the
link is lost.
"""

from __future__ import annotations

import abc
import threading
from collections.abc import Callable, Mapping
from typing import Any

from mill_plant.sim import MachineSim, Measurement

__all__ = ["BACKENDS", "Backend", "BackendError", "KnownOutputs", "SimBackend", "make_backend"]

Vec3 = tuple[float, float, float]
ZERO: Vec3 = (0.0, 0.0, 0.0)


class BackendError(RuntimeError):
    """The backend lost its hardware (no reply, refused request, lost heartbeat): a fault.

    Raised by the per-tick and enable calls; the machine is already in (or on its way to,
    through the hardware's own watchdog) the safe state when it propagates."""


class Backend(abc.ABC):
    """The hardware interface of the axis driver (metres in, volts out, one call per tick)."""

    @abc.abstractmethod
    def open(self, config: Mapping[str, Any] | None = None) -> None:
        """Acquire the hardware (configure transition); leaves amplifiers off, brake on."""

    @abc.abstractmethod
    def read_encoders(self, k: int) -> Vec3:
        """Positions of tick k (m), x/y/z, latched together at t_k."""

    @abc.abstractmethod
    def write_commands(self, k: int, volts: Vec3) -> None:
        """Output the commands of tick k (V); held until the next write (zero-order hold)."""

    @abc.abstractmethod
    def enable_amplifiers(self) -> None:
        """Enable the servo amplifiers (digital output); idempotent."""

    @abc.abstractmethod
    def disable_amplifiers(self) -> None:
        """Disable the servo amplifiers: no motor current whatever the command; idempotent."""

    @abc.abstractmethod
    def engage_brake(self) -> None:
        """Engage the holding brake (de-energise it); idempotent."""

    @abc.abstractmethod
    def release_brake(self) -> None:
        """Release the holding brake (energise it); idempotent."""

    @abc.abstractmethod
    def close(self) -> None:
        """Go to the safe state and release the hardware (cleanup / shutdown); idempotent."""

    @property
    @abc.abstractmethod
    def amplifiers_enabled(self) -> bool:
        """True while the amplifiers are enabled."""

    @property
    @abc.abstractmethod
    def brake_engaged(self) -> bool:
        """True while the brake is engaged."""

    def ground_truth(self, k: int) -> tuple[Vec3, Vec3] | None:
        """(true position m, disturbance m) of tick k, simulation only; None on hardware."""
        return None

    def link_figures(self) -> dict[str, Any]:
        """Figures of the link to the hardware for the run's summary (e.g. the exchange
        latency of a DAQ over a network); {} for a backend without one."""
        return {}

    def threads(self) -> tuple[threading.Thread, ...]:
        """The threads the backend runs beside its caller's (a real-time loop gives them its
        own scheduling: the replies they receive are what it waits for)."""
        return ()


class KnownOutputs:
    """The amplifier and brake outputs as a backend last set them or was told (for backends
    that know them without asking the hardware); a backend starts in the safe state."""

    _amps = False
    _brake = True

    @property
    def amplifiers_enabled(self) -> bool:
        return self._amps

    @property
    def brake_engaged(self) -> bool:
        return self._brake

    def _outputs_safe(self) -> None:
        """Amplifiers off, brake on (what the DAQ's watchdog also leaves)."""
        self._amps, self._brake = False, True


class SimBackend(KnownOutputs, Backend):
    """A `MachineSim` behind the backend interface.

    With the amplifiers enabled and the brake released, `read_encoders(k)` is
    `sim.measure(k).measured` and `write_commands(k, u)` is `sim.apply(u)`: the same calls
    in the same order, so the numbers equal stepping the `MachineSim` directly, bit for bit
    (including its clamping to the command limit and its optional one-tick delay).

    The plant's tick counter follows k: a tick without a write (or a read of a later tick)
    advances the plant with the held commands, as a DAC would keep them on the outputs.
    Writing a tick that was already written raises (the simulated time cannot go back).

    Amplifiers disabled: the plant input is 0 V (no motor current), so the axis coasts per
    its own dynamics; with `delay_ticks=1` the delayed command is dropped as well.
    Brake engaged: the plant is not stepped, so the true position is held exactly; the
    encoder still reads it plus the disturbance of the tick. The brake stops the axis: on
    release it starts from rest where it was held (its state becomes the rest state at its
    position, `MachineSim.come_to_rest`). This is the simplest honest model of a holding
    brake that the LTI plant allows; it does not model the brake's engagement time.
    """

    def __init__(self, sim: MachineSim, start_tick: int = 0) -> None:
        self.sim = sim
        self._next_k = start_tick  # tick of the plant's current state
        self._held: Vec3 = ZERO  # last written commands (V), as given
        self._open = False
        self._last: tuple[int, Measurement] | None = None
        self.last_applied: Vec3 | None = None  # V the plant got in the last step; None = braked

    # -- lifecycle -------------------------------------------------------------------------

    def open(self, config: Mapping[str, Any] | None = None) -> None:
        """Start using the simulator (the config is not used); amplifiers off, brake on."""
        if self._open:
            raise RuntimeError("sim backend is already open")
        self._outputs_safe()
        self._open = True

    def close(self) -> None:
        """Safe state, then closed; idempotent."""
        self._outputs_safe()
        self._open = False

    def enable_amplifiers(self) -> None:
        self._require_open()
        self._amps = True

    def disable_amplifiers(self) -> None:
        self._amps = False

    def engage_brake(self) -> None:
        self._brake = True

    def release_brake(self) -> None:
        self._require_open()
        if self._brake:  # the brake stopped the axis: it starts from rest where it was held
            self.sim.come_to_rest()
        self._brake = False

    @property
    def is_open(self) -> bool:
        """True between `open()` and `close()`."""
        return self._open

    @property
    def next_tick(self) -> int:
        """The tick of the plant's current state (the next one to read)."""
        return self._next_k

    # -- per tick ----------------------------------------------------------------------------

    def read_encoders(self, k: int) -> Vec3:
        """`sim.measure(k).measured` (m), after advancing the plant to tick k if needed."""
        if not self._open:
            self._require_open()
        try:
            if k != self._next_k:
                if k < self._next_k:
                    raise ValueError(f"tick {k} is in the past (plant is at tick {self._next_k})")
                self._advance_to(k)
            m = self.sim.measure(k)
        except Exception:
            self._outputs_safe()
            raise
        self._last = (k, m)
        return m.measured

    def write_commands(self, k: int, volts: Vec3) -> None:
        """Apply the commands of tick k (V) over [t_k, t_k+1) and advance the plant to k+1."""
        if not self._open:
            self._require_open()
        try:
            if k != self._next_k:
                if k < self._next_k:
                    raise ValueError(f"tick {k} was already written (plant is at tick "
                                     f"{self._next_k})")
                self._advance_to(k)
            u = (float(volts[0]), float(volts[1]), float(volts[2]))
            self._held = u
            self._step(u)
        except Exception:
            self._outputs_safe()
            raise

    def ground_truth(self, k: int) -> tuple[Vec3, Vec3] | None:
        """(true, disturbance) of tick k (m) if tick k was the last one read, else None."""
        if self._last is None or self._last[0] != k:
            return None
        m = self._last[1]
        return m.true, m.disturbance

    # -- internals ---------------------------------------------------------------------------

    def _step(self, u: Vec3) -> None:
        """One tick of plant time with u written (respecting amplifiers and brake)."""
        if not self._amps:
            u = ZERO
            if self.sim.delay_ticks:
                self.sim._held = ZERO  # no current now, the delayed command included
        if self._brake:
            if self.sim.delay_ticks:
                self.sim._held = u  # the delay line still shifts; the plant does not move
            self.last_applied = None
        else:
            self.last_applied = self.sim.apply(u)
        self._next_k += 1

    def _advance_to(self, k: int) -> None:
        while self._next_k < k:
            self._step(self._held)

    def _require_open(self) -> None:
        if not self._open:
            raise RuntimeError("sim backend is not open (call open() in configure)")


def _udp_backend(**kwargs: Any) -> Backend:
    """`udp`: the machine behind a DAQ (emulator) process (`mill_plant.udp_backend`)."""
    from mill_plant.udp_backend import UdpBackend  # it imports this module

    return UdpBackend(**kwargs)


BACKENDS: dict[str, Callable[..., Backend]] = {"sim": SimBackend, "udp": _udp_backend}


def make_backend(name: str, **kwargs: Any) -> Backend:
    """A backend by registry name, constructed with `kwargs` (e.g. `sim=MachineSim(...)`)."""
    try:
        cls = BACKENDS[name]
    except KeyError:
        known = ", ".join(sorted(BACKENDS))
        raise ValueError(f"unknown backend {name!r}; known backends: {known}") from None
    return cls(**kwargs)
