"""Reading rosbag2 MCAP bags at array speed: numpy over the chunk payloads.

`index_mcap` reads an MCAP file's summary (channels, schemas, chunk indexes) and each
chunk's MessageIndex records with `numpy.frombuffer`: per channel, every message's log time
and byte offset in the file, without touching the messages. `payloads` then gathers one
channel's payloads as an (N, size) uint8 array when they all have the same size, which
`mill_common.wire.Layout.decode` turns into field arrays. Strings (the scenario, faults) are decoded
here by hand. No rosbags, no per-message Python.

`index_mcap` returns None for what it does not read (no summary, i.e. a killed recorder's
bag before `millctl recover`; compressed chunks; chunks without message indexes): callers
fall back to rosbags' AnyReader, the reader of record for foreign bags.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["McapIndex", "ChannelIndex", "index_mcap", "cdr_strings"]

_MAGIC = b"\x89MCAP0\r\n"
_OP_SCHEMA, _OP_CHANNEL, _OP_CHUNK_INDEX, _OP_FOOTER = 0x03, 0x04, 0x08, 0x02
_OP_MESSAGE, _OP_MESSAGE_INDEX, _OP_CHUNK = 0x05, 0x07, 0x06
_INDEX_DTYPE = np.dtype([("t", "<u8"), ("offset", "<u8")])
_HEAD = 31  # Message record: opcode, length, channel, sequence, log time, publish time


@dataclass
class ChannelIndex:
    """One channel: topic, type, and per message (log time order) its log time (ns) and the
    file offset of its Message record."""

    id: int
    topic: str
    msgtype: str  # schema name, e.g. sensor_msgs/msg/JointState
    encoding: str  # message encoding, 'cdr' for rosbag2
    times: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    offsets: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))


@dataclass
class McapIndex:
    """The whole file (as a uint8 array) and its channels by topic."""

    data: np.ndarray
    channels: dict[str, ChannelIndex]

    def _rows(self, starts: np.ndarray, width: int) -> np.ndarray:
        """(N, width) uint8: `width` bytes from each offset. Runs of equally spaced offsets
        (a tick-major chunk) are copied as strided views, the rest gathered."""
        n = len(starts)
        out = np.empty((n, width), np.uint8)
        if not n:
            return out
        step = np.diff(starts)
        cuts = np.flatnonzero(step[1:] != step[:-1]) + 1  # a run ends where the step changes
        bounds = np.concatenate([[0], cuts + 1, [n]]) if n > 2 else np.array([0, n])
        data = self.data
        for i, j in zip(bounds[:-1].tolist(), bounds[1:].tolist()):
            if j - i == 0:
                continue
            base = int(starts[i])
            stride = int(starts[i + 1] - base) if j - i > 1 else width
            if stride <= 0 or base + stride * (j - i - 1) + width > len(data):
                out[i:j] = data[starts[i:j, None] + np.arange(width)[None, :]]
                continue
            out[i:j] = np.lib.stride_tricks.as_strided(data[base:], shape=(j - i, width),
                                                       strides=(stride, 1))
        return out

    def record_lengths(self, ch: ChannelIndex) -> np.ndarray:
        """Payload sizes (bytes) of a channel's messages."""
        raw = self._rows(ch.offsets + 1, 8)
        return raw.view("<u8").reshape(-1).astype(np.int64) - 22

    def payloads(self, ch: ChannelIndex) -> np.ndarray | None:
        """(N, size) uint8 payloads of a channel whose messages all have one size, else None."""
        if not len(ch.offsets):
            return np.zeros((0, 0), np.uint8)
        sizes = self.record_lengths(ch)
        if np.any(sizes != sizes[0]):
            return None
        return self._rows(ch.offsets + _HEAD, int(sizes[0]))

    def payload(self, ch: ChannelIndex, i: int) -> bytes:
        """Message i's payload bytes."""
        off = int(ch.offsets[i])
        size = int(self.data[off + 1:off + 9].view("<u8")[0]) - 22
        return self.data[off + _HEAD:off + _HEAD + size].tobytes()


def _string(buf: bytes, pos: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", buf, pos)
    pos += 4
    return buf[pos:pos + n].decode(), pos + n


def index_mcap(path: str | Path) -> McapIndex | None:
    """The message index of an MCAP file written with a summary and uncompressed,
    indexed chunks; None if the file is not of that kind (read it with rosbags)."""
    raw = Path(path).read_bytes()
    if len(raw) < 2 * len(_MAGIC) + 29 or raw[:8] != _MAGIC or raw[-8:] != _MAGIC:
        return None
    foot = len(raw) - 8 - 29
    if raw[foot] != _OP_FOOTER:
        return None
    summary_start, summary_offsets = struct.unpack_from("<QQ", raw, foot + 9)
    if not summary_start:
        return None
    end = summary_offsets or foot
    schemas: dict[int, str] = {}
    channels: dict[int, ChannelIndex] = {}
    chunks: list[tuple[int, list[tuple[int, int]]]] = []
    pos = summary_start
    while pos < end:
        op, length = raw[pos], struct.unpack_from("<Q", raw, pos + 1)[0]
        body = pos + 9
        if op == _OP_SCHEMA:
            sid = struct.unpack_from("<H", raw, body)[0]
            schemas[sid], _ = _string(raw, body + 2)
        elif op == _OP_CHANNEL:
            cid, sid = struct.unpack_from("<HH", raw, body)
            topic, p = _string(raw, body + 4)
            enc, _ = _string(raw, p)
            channels[cid] = ChannelIndex(cid, topic, schemas.get(sid, ""), enc)
        elif op == _OP_CHUNK_INDEX:
            chunk_start = struct.unpack_from("<Q", raw, body + 16)[0]
            (n_idx,) = struct.unpack_from("<I", raw, body + 32)
            offs = [struct.unpack_from("<HQ", raw, body + 36 + 10 * i) for i in range(n_idx // 10)]
            p = body + 36 + n_idx + 8
            compression, _ = _string(raw, p)
            if compression:
                return None
            chunks.append((chunk_start, offs))
        pos = body + length
    data = np.frombuffer(raw, np.uint8)
    parts: dict[int, list[tuple[np.ndarray, np.ndarray]]] = {cid: [] for cid in channels}
    for chunk_start, offs in chunks:
        if raw[chunk_start] != _OP_CHUNK:
            return None
        comp_len = struct.unpack_from("<I", raw, chunk_start + 9 + 28)[0]
        records = chunk_start + 9 + 32 + comp_len + 8  # first record of the chunk's data
        if not offs:
            chunk_len = struct.unpack_from("<Q", raw, chunk_start + 9 + 16)[0]
            if chunk_len and _has_messages(raw, records, records + chunk_len):
                return None  # messages without an index: leave them to rosbags
        for cid, off in offs:
            if raw[off] != _OP_MESSAGE_INDEX or cid not in parts:
                return None
            (nbytes,) = struct.unpack_from("<I", raw, off + 11)
            entries = np.frombuffer(raw, _INDEX_DTYPE, nbytes // 16, off + 15)
            parts[cid].append((entries["t"].astype(np.int64),
                               entries["offset"].astype(np.int64) + records))
    by_topic: dict[str, ChannelIndex] = {}
    for cid, ch in channels.items():
        if parts[cid]:
            t = np.concatenate([p[0] for p in parts[cid]])
            o = np.concatenate([p[1] for p in parts[cid]])
            if len(t) > 1 and np.any(t[1:] < t[:-1]):  # log-time order, as readers give it
                order = np.argsort(t, kind="stable")
                t, o = t[order], o[order]
            ch.times, ch.offsets = t, o
        if ch.topic in by_topic:  # one topic on two channels (two types): not ours
            return None
        by_topic[ch.topic] = ch
    for ch in by_topic.values():
        if len(ch.offsets) and (np.any(data[ch.offsets] != _OP_MESSAGE)):
            return None
    return McapIndex(data, by_topic)


def _has_messages(raw: bytes, pos: int, end: int) -> bool:
    while pos < end:
        if raw[pos] == _OP_MESSAGE:
            return True
        pos += 9 + struct.unpack_from("<Q", raw, pos + 1)[0]
    return False


def cdr_strings(payload: bytes, count: int, after_header: bool) -> list[str]:
    """`count` consecutive CDR strings of a little-endian message (after a std_msgs/Header
    if `after_header`): std_msgs/String is (payload, 1, False), mill_msgs/Fault's axis, code
    and detail are (payload, 3, True)."""
    if payload[:2] != b"\x00\x01":
        raise ValueError("not little-endian CDR")
    pos = 4
    if after_header:
        pos += 8
        _, pos = _cdr_string(payload, pos)
    out = []
    for _ in range(count):
        s, pos = _cdr_string(payload, pos)
        out.append(s)
    return out


def _cdr_string(payload: bytes, pos: int) -> tuple[str, int]:
    pos += -(pos - 4) % 4  # align the length to 4 (relative to the CDR body)
    (n,) = struct.unpack_from("<I", payload, pos)
    pos += 4
    if n == 0 or pos + n > len(payload) or payload[pos + n - 1] != 0:
        raise ValueError("malformed CDR string")
    return payload[pos:pos + n - 1].decode(), pos + n
