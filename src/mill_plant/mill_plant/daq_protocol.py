"""The datagram protocol between the `udp` backend and the DAQ emulator (pure Python).

One UDP datagram per message, little-endian. Every message starts with the header
`MDAQ`, version (u8), kind (u8), flags (u16), sequence number (u32), tick (i64): 20 bytes.
A request carries a sequence number the driver increments per exchange; the reply echoes it
(flag REPLY, or ERROR with a UTF-8 reason as payload), so a late or duplicated reply is told
apart from the one awaited, and a repeated request (the driver retrying after a timeout) is
answered from the emulator's cache instead of being executed twice.

kind        request payload             reply payload
OPEN        -                           state
READ        - (tick k)                  measured, true, disturbance: 9 x f64 (m)
WRITE       3 x f64 (V, tick k)         state
ENABLE / DISABLE / RELEASE / ENGAGE     state (amplifiers, brake)
CLOSE       -                           state
STATUS      -                           state, heartbeat age of the driver (f64, s)
HEARTBEAT   state (emulator) or - (driver); never answered. Both sides send one every
            heartbeat period; the emulator disables its amplifiers and engages the brake on
            its own when the driver's heartbeats stop, and the driver faults when the
            emulator's stop.
state: amplifiers enabled (u8), brake engaged (u8), the plant's next tick (i64).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

__all__ = ["Kind", "Message", "State", "ProtocolError", "encode", "decode", "pack_state",
           "unpack_state", "pack_floats", "unpack_floats", "REPLY", "ERROR",
           "HEARTBEAT_PERIOD_S", "HEARTBEAT_TIMEOUT_S", "HANDSHAKE_TIMEOUT_S"]

MAGIC = b"MDAQ"
VERSION = 1
_HEADER = struct.Struct("<4sBBHIq")
_STATE = struct.Struct("<BBq")
REPLY = 0x1
ERROR = 0x2
MAX_DATAGRAM = 512

# The defaults of both ends (the driver's parameters, the emulator's options). A heartbeat
# every 20 ms; 1 s without one is a lost link either way: on a loaded 2-core machine (load
# 13-18) the emulator saw gaps of up to 0.71 s between a live driver's heartbeats, and a
# 0.25 s timeout dropped 2 of 6 sessions of a lockstep run.
HEARTBEAT_PERIOD_S = 0.02
HEARTBEAT_TIMEOUT_S = 1.0
HANDSHAKE_TIMEOUT_S = 1.0  # per try of a bring-up exchange (OPEN, safe state, ENABLE, RELEASE)


class Kind:
    OPEN = 1
    READ = 2
    WRITE = 3
    ENABLE = 4
    DISABLE = 5
    RELEASE = 6
    ENGAGE = 7
    CLOSE = 8
    STATUS = 9
    HEARTBEAT = 10


class ProtocolError(ValueError):
    """A datagram that is not a message of this protocol."""


@dataclass(frozen=True)
class Message:
    kind: int
    seq: int
    tick: int = 0
    flags: int = 0
    payload: bytes = b""


@dataclass(frozen=True)
class State:
    amplifiers_enabled: bool
    brake_engaged: bool
    next_tick: int


def encode(m: Message) -> bytes:
    return _HEADER.pack(MAGIC, VERSION, m.kind, m.flags, m.seq & 0xFFFFFFFF, m.tick) + m.payload


def decode(data: bytes) -> Message:
    if len(data) < _HEADER.size:
        raise ProtocolError(f"datagram of {len(data)} bytes is shorter than the header")
    magic, version, kind, flags, seq, tick = _HEADER.unpack_from(data)
    if magic != MAGIC or version != VERSION:
        raise ProtocolError(f"not a version-{VERSION} MDAQ datagram")
    return Message(kind, seq, tick, flags, data[_HEADER.size:])


def pack_state(s: State) -> bytes:
    return _STATE.pack(int(s.amplifiers_enabled), int(s.brake_engaged), s.next_tick)


def unpack_state(payload: bytes) -> State:
    if len(payload) < _STATE.size:
        raise ProtocolError("state payload too short")
    amps, brake, tick = _STATE.unpack_from(payload)
    return State(bool(amps), bool(brake), tick)


def pack_floats(values: tuple[float, ...]) -> bytes:
    return struct.pack(f"<{len(values)}d", *values)


def unpack_floats(payload: bytes, n: int, offset: int = 0) -> tuple[float, ...]:
    if len(payload) < offset + 8 * n:
        raise ProtocolError(f"payload too short for {n} floats")
    return struct.unpack_from(f"<{n}d", payload, offset)
