"""A DAQ emulator: the simulated machine behind a UDP socket, as a separate process.

The source's machine sat behind NI DAQ cards driven from LabVIEW; this process plays that
part for the `udp` backend of `axis_driver` (and of the manager): it owns the plant
simulation (the same `SimBackend` the `sim` backend uses in-process, so the numbers are the
same), its encoders and its amplifier enables and brake, and speaks `mill_plant.daq_protocol`.

It is a machine that runs for as long as it is driven: any machine model file (friction
included), any disturbance list of scenario syntax (noise seeded by `--seed`), each tick's
disturbance evaluated as the tick comes (`DisturbanceTable` without end, in chunks of
`REALTIME_CHUNK_TICKS`), so it needs no run length and gives, tick for tick, the values a
plant of any length gives. A cutting load is refused: it is computed from the run's path,
which a machine does not know.

One driver at a time holds the session (its OPEN). The driver's ticks count from 0 in each
session; the machine's own state and time go on across sessions (a second run starts where
the first left the axes, braked). The emulator sends a heartbeat to the driver
every `heartbeat_period_s` and watches the driver's: when none has arrived for
`heartbeat_timeout_s` it disables the amplifiers and engages the brake on its own and drops
the session (the driver must OPEN again), whatever the driver still believes. `millctl run`
passes the driver's own `heartbeat_period_s` and `heartbeat_timeout_s` (mill_graph.daq);
the longest gap between the driver's heartbeats is logged when a session ends.

    daq_emulator --bind 127.0.0.1:47800 --model machine_default --rate-hz 1000 --seed 0
"""

from __future__ import annotations

import argparse
import os
import random
import select
import signal
import socket
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

from mill_common.config import ConfigError
from mill_common.machine import load_machine_model
from mill_plant import daq_protocol as p
from mill_plant.backends import SimBackend
from mill_plant.cutting import Cutting
from mill_plant.disturbance import REALTIME_CHUNK_TICKS, DisturbanceTable, parse_disturbance_text
from mill_plant.sim import MachineSim

__all__ = ["DaqEmulator", "machine_sim", "parse_address", "main"]

DEFAULT_PORT = 47800


def parse_address(text: str, default_port: int = DEFAULT_PORT) -> tuple[str, int]:
    """`host:port`, `host` or `[v6]:port` -> (host, port)."""
    text = text.strip()
    if text.startswith("["):
        host, _, rest = text[1:].partition("]")
        port = rest.lstrip(":")
    elif text.count(":") == 1:
        host, port = text.split(":")
    else:
        host, port = text, ""
    try:
        n = int(port) if port else default_port
    except ValueError:
        raise ValueError(f"bad UDP address {text!r} (expected host:port)") from None
    if not host or not 0 <= n <= 65535:
        raise ValueError(f"bad UDP address {text!r} (expected host:port)")
    return host, n


def machine_sim(model: str, rate_hz: float, disturbance_text: str = "[]", seed: int = 0,
                delay_ticks: int = 0) -> MachineSim:
    """The simulated machine from the plant parameters (`disturbance` in scenario syntax),
    its disturbance without end; ConfigError for a cutting load (it needs the run's path).
    The first chunk is evaluated now (numpy's first call, off the first READ)."""
    terms = parse_disturbance_text(disturbance_text)
    if any(isinstance(t, Cutting) for t in terms):
        raise ConfigError("disturbance: a cutting load is computed from the run's path, which "
                          "the DAQ emulator does not know (run it with plant_sim or the sim "
                          "backend)")
    table = DisturbanceTable(terms, rate_hz, None, seed, REALTIME_CHUNK_TICKS)
    table.at(0)
    return MachineSim(load_machine_model(model), rate_hz, table, delay_ticks)


class DaqEmulator:
    """The protocol server around a `SimBackend` (single-threaded: `serve()` loops)."""

    def __init__(self, backend: SimBackend, sock: socket.socket,
                 heartbeat_period_s: float = p.HEARTBEAT_PERIOD_S,
                 heartbeat_timeout_s: float = p.HEARTBEAT_TIMEOUT_S,
                 loss_rate: float = 0.0, log: Callable[[str], None] | None = None) -> None:
        self.backend = backend
        self.sock = sock
        self.period = heartbeat_period_s
        self.timeout = heartbeat_timeout_s
        self.peer: Any = None
        self.peer_heartbeat = 0.0  # monotonic time of the driver's last heartbeat
        self.longest_gap = 0.0  # between the driver's heartbeats in this session (s)
        self._cache: tuple[int, bytes] | None = None  # (seq, reply) of the last exchange
        self.base = 0  # the machine's tick of the session's tick 0
        self._next_hb = 0.0
        self._loss = random.Random(1) if loss_rate > 0 else None
        self._loss_rate = loss_rate
        self.log = log or (lambda s: print(f"daq_emulator: {s}", file=sys.stderr, flush=True))
        self.heartbeat_trips = 0

    # -- the loop ----------------------------------------------------------------------------
    def serve(self, until: Callable[[], bool] = lambda: False) -> None:
        while not until():
            r, _, _ = select.select([self.sock], [], [], self.period / 2)
            now = time.monotonic()
            while r:  # every datagram that has arrived, before the watchdog judges: a
                try:  # heartbeat queued while this process was not scheduled still counts
                    data, addr = self.sock.recvfrom(p.MAX_DATAGRAM, socket.MSG_DONTWAIT)
                except OSError:  # nothing more (or a refused send's error)
                    break
                if data:
                    self.handle(data, addr, now)
            self._watch(now)

    def _watch(self, now: float) -> None:
        if self.peer is None:
            return
        if now - self.peer_heartbeat > self.timeout:
            self.heartbeat_trips += 1
            self.backend.disable_amplifiers()
            self.backend.engage_brake()
            self.log(f"driver heartbeat lost ({now - self.peer_heartbeat:.3f} s > "
                     f"{self.timeout:g} s): amplifiers disabled, brake engaged, session dropped"
                     f" ({self._gap_text()})")
            self.peer = None
            self._cache = None
            return
        if now >= self._next_hb:
            self._next_hb = now + self.period
            st = self.state()
            self._send_raw(p.encode(p.Message(p.Kind.HEARTBEAT, 0, st.next_tick, 0,
                                              p.pack_state(st))), self.peer)

    def _gap_text(self) -> str:
        return f"longest driver heartbeat gap {self.longest_gap:.3f} s"

    def state(self) -> p.State:
        """Amplifiers, brake, and the next tick of the session (its ticks count from 0)."""
        b = self.backend
        return p.State(b.amplifiers_enabled, b.brake_engaged, b.next_tick - self.base)

    # -- one datagram ------------------------------------------------------------------------
    def handle(self, data: bytes, addr: Any, now: float) -> None:
        try:
            m = p.decode(data)
        except p.ProtocolError:
            return
        if m.flags & (p.REPLY | p.ERROR):
            return
        if m.kind == p.Kind.HEARTBEAT:
            if addr == self.peer:
                self.longest_gap = max(self.longest_gap, now - self.peer_heartbeat)
                self.peer_heartbeat = now
            return
        if m.kind == p.Kind.STATUS:
            age = now - self.peer_heartbeat if self.peer is not None else -1.0
            self._reply(m, addr, p.pack_state(self.state()) + p.pack_floats((age,)))
            return
        if m.kind == p.Kind.OPEN:
            if self.peer is not None and addr != self.peer:
                self._reply(m, addr, b"another driver holds the session", error=True)
                return
            if self.peer is None:
                self.peer, self.peer_heartbeat, self._cache = addr, now, None
                self.longest_gap = 0.0
                if not self.backend.is_open:
                    self.backend.open()
                self.base = self.backend.next_tick  # the session's tick 0
                self.backend.disable_amplifiers()
                self.backend.engage_brake()
                self.log(f"session opened by {addr[0]}:{addr[1]}")
            self._reply(m, addr, p.pack_state(self.state()), cache=True)
            return
        if addr != self.peer:
            self._reply(m, addr, b"no session: OPEN first (heartbeat lost?)", error=True)
            return
        if self._cache is not None and self._cache[0] == m.seq:  # a retried request
            self._send_raw(self._cache[1], addr)
            return
        try:
            payload = self._execute(m)
        except Exception as exc:  # SimBackend puts itself in the safe state first
            self._reply(m, addr, str(exc).encode()[:400], error=True, cache=True)
            return
        self._reply(m, addr, payload, cache=True)

    def _execute(self, m: p.Message) -> bytes:
        b, k = self.backend, p.Kind
        if m.kind == k.READ:
            tick = self.base + m.tick
            meas = b.read_encoders(tick)
            true, dist = b.ground_truth(tick) or ((0.0,) * 3, (0.0,) * 3)
            return p.pack_floats((*meas, *true, *dist))
        if m.kind == k.WRITE:
            u = p.unpack_floats(m.payload, 3)
            b.write_commands(self.base + m.tick, (u[0], u[1], u[2]))
        elif m.kind == k.ENABLE:
            b.enable_amplifiers()
        elif m.kind == k.DISABLE:
            b.disable_amplifiers()
        elif m.kind == k.RELEASE:
            b.release_brake()
        elif m.kind == k.ENGAGE:
            b.engage_brake()
        elif m.kind == k.CLOSE:
            b.close()
            self.peer = None
            self.log(f"session closed by the driver ({self._gap_text()})")
        else:
            raise ValueError(f"unknown request kind {m.kind}")
        return p.pack_state(self.state())

    def _reply(self, m: p.Message, addr: Any, payload: bytes, error: bool = False,
               cache: bool = False) -> None:
        data = p.encode(p.Message(m.kind, m.seq, m.tick, p.ERROR if error else p.REPLY,
                                  payload))
        if cache:
            self._cache = (m.seq, data)
        self._send_raw(data, addr)

    def _send_raw(self, data: bytes, addr: Any) -> None:
        if self._loss is not None and self._loss.random() < self._loss_rate:
            return
        try:
            self.sock.sendto(data, addr)
        except OSError:
            pass


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="daq_emulator", description=__doc__.split("\n")[0])
    ap.add_argument("--bind", default=f"127.0.0.1:{DEFAULT_PORT}",
                    help="UDP address to listen on, host:port (port 0: any free port)")
    ap.add_argument("--model", default="machine_default", help="machine model file or name")
    ap.add_argument("--rate-hz", type=float, default=1000.0, help="sampling rate (Hz)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the noise disturbances")
    ap.add_argument("--disturbance", default="[]",
                    help="disturbance terms (scenario YAML), evaluated tick by tick without end")
    ap.add_argument("--delay-ticks", type=int, default=0, choices=(0, 1))
    ap.add_argument("--heartbeat-period-s", type=float, default=p.HEARTBEAT_PERIOD_S,
                    help="heartbeat period (s)")
    ap.add_argument("--heartbeat-timeout-s", type=float, default=p.HEARTBEAT_TIMEOUT_S,
                    help="no driver heartbeat this long (s): amplifiers off, brake on")
    ap.add_argument("--loss-rate", type=float, default=0.0,
                    help="test only: drop this share of outgoing datagrams")
    ap.add_argument("--port-file", default=None,
                    help="write the bound address (host:port) to this file once listening")
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        host, port = parse_address(args.bind)
        if not (args.rate_hz > 0 and args.heartbeat_period_s > 0
                and args.heartbeat_timeout_s > args.heartbeat_period_s
                and 0 <= args.loss_rate < 1):
            raise ValueError("need rate, heartbeat period > 0, timeout > period, "
                             "0 <= loss rate < 1")
        sim = machine_sim(args.model, args.rate_hz, args.disturbance, args.seed,
                          args.delay_ticks)
        info = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)[0]
        sock = socket.socket(info[0], socket.SOCK_DGRAM)
        sock.bind(info[4])
    except (ConfigError, ValueError, OSError) as exc:
        print(f"daq_emulator: error: {exc}", file=sys.stderr)
        return 2
    stop = {"flag": False}

    def on_signal(signum, frame):
        stop["flag"] = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    emu = DaqEmulator(SimBackend(sim), sock, args.heartbeat_period_s,
                      args.heartbeat_timeout_s, args.loss_rate)
    bound = sock.getsockname()
    emu.log(f"listening on {bound[0]}:{bound[1]}")
    if args.port_file:
        tmp = f"{args.port_file}.tmp"
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(f"{bound[0]}:{bound[1]}\n")
        os.replace(tmp, args.port_file)
    try:
        emu.serve(until=lambda: stop["flag"])
    finally:
        emu.backend.close()
        sock.close()
        emu.log("stopped: amplifiers disabled, brake engaged")
    return 0


if __name__ == "__main__":
    sys.exit(main())
