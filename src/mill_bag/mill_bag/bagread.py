"""Reading rosbag2 MCAP bags at array speed: numpy over the chunk payloads.

`index_mcap` memory-maps an MCAP file and reads its summary (channels, schemas, chunk
indexes) and each chunk's MessageIndex records with `numpy.frombuffer`: per channel, every
message's log time and byte offset in the file, without touching the messages.
`McapIndex.fields` then decodes one channel of a fixed layout (`mill_common.wire.Layout`)
into field arrays: the records are gathered a block at a time (one numpy gather each,
whatever their spacing: tick-major offline bags and graph recorders' bags alike), their
headers and every template byte checked, the fields copied out. Strings (the scenario,
faults) are decoded here by hand. No rosbags, no per-message Python.

`index_mcap` returns None for what it does not read (no summary, i.e. a killed recorder's
bag before `millctl recover`; compressed chunks; chunks without message indexes; a damaged
summary): callers fall back to rosbags' AnyReader, the reader of record for foreign bags.
"""

from __future__ import annotations

import mmap
import os
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mill_common.wire import Layout

__all__ = ["McapIndex", "ChannelIndex", "index_mcap", "cdr_strings"]

_MAGIC = b"\x89MCAP0\r\n"
_OP_SCHEMA, _OP_CHANNEL, _OP_CHUNK_INDEX, _OP_FOOTER = 0x03, 0x04, 0x08, 0x02
_OP_MESSAGE, _OP_MESSAGE_INDEX, _OP_CHUNK = 0x05, 0x07, 0x06
_HEAD = 31  # Message record: opcode, length, channel, sequence, log time, publish time
_RECORD_DTYPE = np.dtype({"names": ["op", "length", "channel"], "formats": ["u1", "<u8", "<u2"],
                          "offsets": [0, 1, 9], "itemsize": _HEAD})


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
    """The whole file (a read-only uint8 view of its memory map) and its channels by topic."""

    data: np.ndarray
    channels: dict[str, ChannelIndex]

    def fields(self, ch: ChannelIndex, lay: Layout, block: int = 4096
               ) -> dict[str, np.ndarray] | None:
        """{field: (N, count) float or (N,) bool} of a channel's messages in the fixed
        layout `lay` (`Layout.values`); None unless every one is a Message record of this
        channel with a payload of the layout's size. Raises LayoutMismatch for payloads of
        that size whose template bytes differ.

        The records are copied `block` at a time (one gather each, whatever their spacing)
        into a buffer that stays in the CPU cache, and decoded from there."""
        n, data, width = len(ch.offsets), self.data, _HEAD + lay.size
        out = lay.empty(n)
        if not n:
            return out
        if int(ch.offsets.min()) < 0 or int(ch.offsets.max()) + width > len(data):
            return None
        # every record as one item of a byte-stepped window over the file ('S' items are
        # copied as plain bytes, faster than 'V')
        window = np.ndarray((len(data) - width + 1,), f"S{width}", data, 0, (1,))
        # opcode, record length and channel id (bytes 0..10) are the same in every record
        head = struct.pack("<BQH", _OP_MESSAGE, width - 9, ch.id)
        words = [(a, b, int.from_bytes(head[a:b], "little")) for a, b in ((0, 8), (3, 11))]
        for i in range(0, n, block):
            rows = window[ch.offsets[i:i + block]].view(np.uint8).reshape(-1, width)
            for a, b, want in words:  # as two overlapping uint64 columns
                if np.any(rows[:, a:b].view("<u8") != want):
                    return None
            lay.values(rows[:, _HEAD:], out, i)
        return out

    def payload(self, ch: ChannelIndex, i: int) -> bytes:
        """Message i's payload bytes; ValueError if the index does not point at a Message
        record of the channel inside the file."""
        off, data = int(ch.offsets[i]), self.data
        if off < 0 or off + _HEAD > len(data) or data[off] != _OP_MESSAGE:
            raise ValueError("MessageIndex entry is not a Message record")
        head = data[off:off + _HEAD].copy().view(_RECORD_DTYPE)[0]
        end = off + 9 + int(head["length"])
        if head["channel"] != ch.id or end > len(data) or end < off + _HEAD:
            raise ValueError("MessageIndex entry is not a Message record of its channel")
        return data[off + _HEAD:end].tobytes()


def _string(buf: bytes | mmap.mmap, pos: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", buf, pos)
    pos += 4
    return buf[pos:pos + n].decode(), pos + n


def index_mcap(path: str | Path) -> McapIndex | None:
    """The message index of an MCAP file written with a summary and uncompressed,
    indexed chunks; None if the file is not of that kind (read it with rosbags).

    The file is memory-mapped, not copied (its pages populated at once on Linux: cheaper
    than faulting them in one by one). A file truncated by another process while it is
    read ends this one with SIGBUS: finished bags are never truncated (the recorder only
    appends until it closes; `millctl recover` writes a new file)."""
    with open(path, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        if size < 2 * len(_MAGIC) + 29:
            return None
        try:
            raw = mmap.mmap(f.fileno(), 0, prot=mmap.PROT_READ,
                            flags=mmap.MAP_SHARED | getattr(mmap, "MAP_POPULATE", 0))
        except (OSError, ValueError):
            return None  # not a regular file: rosbags reads or refuses it
    try:
        return _index(raw)
    except (struct.error, IndexError, ValueError, UnicodeDecodeError):
        return None  # a damaged summary or index: rosbags says what is wrong


def _index(raw: mmap.mmap) -> McapIndex | None:
    if raw[:8] != _MAGIC or raw[-8:] != _MAGIC:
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
            offs = list(struct.iter_unpack("<HQ", raw[body + 36:body + 36 + n_idx]))
            p = body + 36 + n_idx + 8
            compression, _ = _string(raw, p)
            if compression:
                return None
            chunks.append((chunk_start, offs))
        pos = body + length
    data = np.frombuffer(raw, np.uint8)
    # per channel: its MessageIndex entries of every chunk and the chunk's first record
    parts: dict[int, list[np.ndarray]] = {cid: [] for cid in channels}
    bases: dict[int, list[tuple[int, int]]] = {cid: [] for cid in channels}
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
            parts[cid].append(np.frombuffer(raw, "<i8", nbytes // 8, off + 15))
            bases[cid].append((records, nbytes // 16))
    by_topic: dict[str, ChannelIndex] = {}
    for cid, ch in channels.items():
        if parts[cid]:
            # (log time, offset in the chunk's records) pairs; uint64 read as int64 (a
            # negative offset is refused by `records`)
            entries = np.concatenate(parts[cid]).reshape(-1, 2)
            i = 0
            for start, count in bases[cid]:  # offsets in the file (in place: no temporaries)
                entries[i:i + count, 1] += start
                i += count
            t, o = entries[:, 0], entries[:, 1]
            if len(t) > 1 and np.any(t[1:] < t[:-1]):  # log-time order, as readers give it
                order = np.argsort(t, kind="stable")
                t, o = t[order], o[order]
            ch.times, ch.offsets = t, o
        if ch.topic in by_topic:  # one topic on two channels (two types): not ours
            return None
        by_topic[ch.topic] = ch
    return McapIndex(data, by_topic)


def _has_messages(raw: mmap.mmap, pos: int, end: int) -> bool:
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
