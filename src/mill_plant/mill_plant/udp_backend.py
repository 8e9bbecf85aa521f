"""The `udp` backend: the machine behind a real I/O boundary (the DAQ emulator, or a DAQ).

Every backend call is one exchange of `mill_plant.daq_protocol` datagrams with the DAQ at
`address`: the request goes out with a fresh sequence number and is repeated (same number:
the DAQ answers a repeat from its cache, never executes it twice) until the reply arrives,
at most `attempts` times `timeout_s`. The bring-up handshake (OPEN and the safe state in
`open`, ENABLE, RELEASE: once per activation, nothing waits on them tick by tick) waits
`handshake_timeout_s` per try instead (at least `timeout_s`), so a per-tick timeout tight
enough to detect a lost link within a few ticks does not also fail the start when one
reply of a busy machine is late. A background thread sends the driver's heartbeat every
`heartbeat_period_s` and notes the DAQ's.

Losing the link is a hardware fault: a request left unanswered, an error reply, or no
heartbeat from the DAQ for `heartbeat_timeout_s` raises `BackendError` from the call that
notices it, and every later call raises too; from then on the driver sends no heartbeat,
so the DAQ disables its amplifiers and engages its brake on its own within its own
heartbeat timeout. `disable_amplifiers`, `engage_brake` and `close` never raise on a dead
link (the machine is made safe by the DAQ's watchdog; the local state reads safe).
"""

from __future__ import annotations

import math
import random
import socket
import threading
import time
from collections.abc import Mapping
from typing import Any

from mill_common.latency import Histogram
from mill_plant import daq_protocol as p
from mill_plant.backends import Backend, BackendError, KnownOutputs, Vec3
from mill_plant.daq_emulator import parse_address

__all__ = ["UdpBackend", "query_status"]

_NAMES = {v: k for k, v in vars(p.Kind).items() if not k.startswith("_")}


class UdpBackend(KnownOutputs, Backend):
    """Backend over UDP to a DAQ (emulator) process."""

    def __init__(self, address: str = "127.0.0.1:47800", timeout_s: float = 0.2,
                 attempts: int = 3, heartbeat_period_s: float = p.HEARTBEAT_PERIOD_S,
                 heartbeat_timeout_s: float = p.HEARTBEAT_TIMEOUT_S, loss_rate: float = 0.0,
                 loss_seed: int = 0,
                 handshake_timeout_s: float = p.HANDSHAKE_TIMEOUT_S) -> None:
        """`loss_rate` (tests only): the share of the per-tick requests (READ, WRITE) and
        heartbeats sent that are dropped, as a failing link would, from the first per-tick
        request on (the bring-up itself is not struck: a lost heartbeat run there could
        drop the DAQ's session before ENABLE and fail the activation instead)."""
        if not (timeout_s > 0 and handshake_timeout_s > 0 and attempts >= 1
                and heartbeat_period_s > 0
                and heartbeat_timeout_s > heartbeat_period_s and 0 <= loss_rate < 1):
            raise ValueError("udp backend: need timeouts > 0, attempts >= 1, heartbeat "
                             "period > 0, heartbeat timeout > period, 0 <= loss rate < 1")
        self.address = parse_address(address)
        self.timeout_s, self.attempts = timeout_s, attempts
        self.handshake_timeout_s = max(timeout_s, handshake_timeout_s)
        self.hb_period, self.hb_timeout = heartbeat_period_s, heartbeat_timeout_s
        self._loss = random.Random(loss_seed) if loss_rate > 0 else None
        self._loss_rate = loss_rate
        self._ticking = False  # a per-tick request has been sent (the loss may strike)
        self._sock: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._cond = threading.Condition()
        self._xlock = threading.Lock()  # one exchange at a time
        self._seq = 0
        self._awaited = -1
        self._reply: p.Message | None = None
        self._peer_hb = 0.0
        self._failed: str | None = None
        self._stop = False
        self._truth: tuple[int, Vec3, Vec3] | None = None
        self.exchanges = 0
        self.retries = 0
        self.exchange_s = Histogram()  # round trip of each per-tick exchange (READ, WRITE)

    # -- link --------------------------------------------------------------------------------
    @property
    def failure(self) -> str | None:
        """Why the link was lost (None while healthy); checks the DAQ's heartbeat."""
        if self._failed is None and self._sock is not None and \
                time.monotonic() - self._peer_hb > self.hb_timeout:
            self._fail(f"no heartbeat from the DAQ at {self._where()} for "
                       f"{time.monotonic() - self._peer_hb:.3f} s")
        return self._failed

    def _where(self) -> str:
        return f"{self.address[0]}:{self.address[1]}"

    def _fail(self, why: str) -> None:
        if self._failed is None:
            self._failed = why
        self._outputs_safe()  # what the DAQ's watchdog will make of it

    def _send(self, data: bytes, per_tick: bool = True) -> None:
        assert self._sock is not None
        if per_tick and self._ticking and self._loss is not None and \
                self._loss.random() < self._loss_rate:
            return  # test only: the datagram is lost (per-tick traffic and heartbeats)
        self._sock.send(data)

    def _run(self) -> None:
        """Receive replies and heartbeats; send the driver's heartbeat every period."""
        sock = self._sock
        assert sock is not None
        sock.settimeout(self.hb_period / 2)
        next_hb = 0.0
        while not self._stop:
            now = time.monotonic()
            if now >= next_hb and self._failed is None:
                next_hb = now + self.hb_period
                try:
                    self._send(p.encode(p.Message(p.Kind.HEARTBEAT, 0)))
                except OSError:
                    pass  # refused (nobody listening): the heartbeat check will tell
            try:
                m = p.decode(sock.recv(p.MAX_DATAGRAM))
            except (TimeoutError, OSError, p.ProtocolError):
                continue
            if m.kind == p.Kind.HEARTBEAT and not m.flags:
                self._peer_hb = time.monotonic()
                continue
            with self._cond:
                if m.seq == self._awaited and m.flags & (p.REPLY | p.ERROR):
                    self._reply = m
                    self._cond.notify_all()

    def _exchange(self, kind: int, tick: int = 0, payload: bytes = b"",
                  handshake: bool = False) -> p.Message:
        """One request and its reply; each try waits `timeout_s` (`handshake_timeout_s` for
        a `handshake` exchange)."""
        timeout_s = self.handshake_timeout_s if handshake else self.timeout_s
        with self._xlock:
            if self._sock is None:
                raise BackendError("udp backend is not open (call open() in configure)")
            if self.failure is not None:
                raise BackendError(f"DAQ link lost: {self._failed}")
            self._seq = (self._seq + 1) & 0xFFFFFFFF
            data = p.encode(p.Message(kind, self._seq, tick, 0, payload))
            with self._cond:
                self._awaited, self._reply = self._seq, None
            self.exchanges += 1
            per_tick = kind in (p.Kind.READ, p.Kind.WRITE)
            self._ticking = self._ticking or per_tick
            sent = time.monotonic()
            for attempt in range(self.attempts):
                if attempt:
                    self.retries += 1
                try:
                    self._send(data, per_tick=per_tick)
                except OSError as exc:
                    self._fail(f"{_NAMES[kind]} of tick {tick} to {self._where()}: {exc}")
                    raise BackendError(f"DAQ link lost: {self._failed}") from None
                with self._cond:
                    self._cond.wait_for(lambda: self._reply is not None, timeout_s)
                    reply = self._reply
                if reply is not None:
                    if per_tick:
                        self.exchange_s.add(time.monotonic() - sent)
                    break
            else:
                self._fail(f"no reply to {_NAMES[kind]} of tick {tick} from {self._where()} "
                           f"({self.attempts} x {timeout_s:g} s)")
                raise BackendError(f"DAQ link lost: {self._failed}")
            if reply.flags & p.ERROR:
                self._fail(f"DAQ refused {_NAMES[kind]} of tick {tick}: "
                           f"{reply.payload.decode(errors='replace')}")
                raise BackendError(self._failed)
            if kind != p.Kind.READ:
                st = p.unpack_state(reply.payload)
                self._amps, self._brake = st.amplifiers_enabled, st.brake_engaged
            return reply

    # -- Backend -------------------------------------------------------------------------------
    def open(self, config: Mapping[str, Any] | None = None) -> None:
        """Connect, take the DAQ's session, and put it in the safe state."""
        if self._sock is not None:
            raise RuntimeError("udp backend is already open")
        info = socket.getaddrinfo(*self.address, type=socket.SOCK_DGRAM)[0]
        sock = socket.socket(info[0], socket.SOCK_DGRAM)
        sock.connect(info[4])  # replies from anywhere else are not received
        self._sock, self._stop, self._failed = sock, False, None
        self._peer_hb = time.monotonic()  # the DAQ's first heartbeat follows the OPEN
        self._thread = threading.Thread(target=self._run, name="udp-backend", daemon=True)
        self._thread.start()
        try:
            self._exchange(p.Kind.OPEN, handshake=True)
            self._exchange(p.Kind.DISABLE, handshake=True)
            self._exchange(p.Kind.ENGAGE, handshake=True)
        except BaseException:
            self.close()
            raise

    def read_encoders(self, k: int) -> Vec3:
        v = p.unpack_floats(self._exchange(p.Kind.READ, k).payload, 9)
        self._truth = (k, (v[3], v[4], v[5]), (v[6], v[7], v[8]))
        return v[0], v[1], v[2]

    def write_commands(self, k: int, volts: Vec3) -> None:
        self._exchange(p.Kind.WRITE, k, p.pack_floats(
            (float(volts[0]), float(volts[1]), float(volts[2]))))

    def enable_amplifiers(self) -> None:
        self._exchange(p.Kind.ENABLE, handshake=True)

    def release_brake(self) -> None:
        self._exchange(p.Kind.RELEASE, handshake=True)

    def disable_amplifiers(self) -> None:
        self._best_effort(p.Kind.DISABLE)

    def engage_brake(self) -> None:
        self._best_effort(p.Kind.ENGAGE)

    def _best_effort(self, kind: int) -> None:
        try:
            self._exchange(kind)
        except BackendError:
            self._outputs_safe()

    def close(self) -> None:
        """Safe state and CLOSE (best effort), then the socket; idempotent."""
        if self._sock is None:
            return
        self._best_effort(p.Kind.DISABLE)
        self._best_effort(p.Kind.ENGAGE)
        self._best_effort(p.Kind.CLOSE)
        self._stop = True
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        self._sock.close()
        self._sock, self._thread = None, None
        self._outputs_safe()

    def link_figures(self) -> dict[str, Any]:
        """`exchanges` and `retries` (every request), the round trip of the per-tick ones
        (READ, WRITE: request sent to reply received, retries included) `exchange_p50_s`,
        `exchange_p99_s` (to 1 us) and `exchange_max_s`, and the DAQ's `address`."""
        h = self.exchange_s
        return {"address": self._where(), "exchanges": self.exchanges,
                "retries": self.retries, "exchange_p50_s": h.percentile(0.5),
                "exchange_p99_s": h.percentile(0.99),
                "exchange_max_s": h.max_s if h.count else math.nan}

    def threads(self) -> tuple[threading.Thread, ...]:
        """The receiver (replies, heartbeats) and heartbeat thread, while open."""
        return (self._thread,) if self._thread is not None else ()

    def ground_truth(self, k: int) -> tuple[Vec3, Vec3] | None:
        """(true, disturbance) of tick k (m) as the emulator reported it with the reading."""
        if self._truth is None or self._truth[0] != k:
            return None
        return self._truth[1], self._truth[2]


def query_status(address: str, timeout_s: float = 1.0) -> tuple[p.State, float]:
    """(state, age of the driver's last heartbeat in s; -1 = no session) of a DAQ, asked
    from a socket of its own (any host may ask; it changes nothing)."""
    addr = parse_address(address)
    info = socket.getaddrinfo(*addr, type=socket.SOCK_DGRAM)[0]
    with socket.socket(info[0], socket.SOCK_DGRAM) as sock:
        sock.connect(info[4])
        sock.settimeout(timeout_s)
        sock.send(p.encode(p.Message(p.Kind.STATUS, 1)))
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            m = p.decode(sock.recv(p.MAX_DATAGRAM))
            if m.kind == p.Kind.STATUS and m.flags & p.REPLY:
                return p.unpack_state(m.payload), p.unpack_floats(m.payload, 1, 10)[0]
    raise TimeoutError(f"no STATUS reply from {address}")
