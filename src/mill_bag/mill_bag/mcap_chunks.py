"""MCAP message records and chunks assembled in bulk, on rosbags' rosbag2 writer.

rosbags' `Writer` (MCAP storage) writes one message at a time: a Message record into the
open chunk, an index entry, and when the chunk passes 1 MiB the Chunk record, its
MessageIndex records and a ChunkIndex for the summary. That costs about 12 us per message.
Here the same records are built as numpy byte arrays for many messages at once
(`RecordRun`), and `ChunkSink` cuts them into chunks at exactly the points rosbags would
(after the message that takes the open chunk past 1 MiB) and writes Chunk, MessageIndex and
ChunkIndex records with the same bytes. The rosbags writer still writes the file header,
the schema and channel records (into the open chunk, as it does), the summary, the footer
and metadata.yaml, from the counts and times kept up to date here. So a bag written in bulk
is byte for byte the bag rosbags writes message by message (tested).

The rosbags (0.11) internals this relies on are touched in this module only:
`Writer.storage` (`McapWriter`: `bio`, `chunk` (`PendingChunk`), `chunks`, `channel_stats`,
`message_start_time`, `message_end_time`) and `Writer.counts`, `min_timestamp`,
`max_timestamp`; and the name `YAML` in `rosbags.rosbag2.writer`, which `fast_yaml`
replaces while it is entered (`bagmeta.FastSafeYAML`: the same text, 50x faster).
"""

from __future__ import annotations

import contextlib
import struct
import threading
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from io import BytesIO
from typing import Any

import numpy as np

__all__ = ["CHUNK_LIMIT", "RecordRun", "ChunkSink", "fast_yaml"]

CHUNK_LIMIT = 2**20  # rosbags closes a chunk once its records exceed this many bytes
_OP_MESSAGE, _OP_CHUNK, _OP_MESSAGE_INDEX = 0x05, 0x06, 0x07
_HEAD = 31  # opcode u8, length u64, channel u16, sequence u32, log time u64, publish u64
_HEAD_DTYPE = np.dtype({"names": ["op", "length", "channel", "sequence", "log", "publish"],
                        "formats": ["u1", "<u8", "<u2", "<u4", "<u8", "<u8"],
                        "offsets": [0, 1, 9, 11, 15, 23], "itemsize": _HEAD})
_HEAD_STRUCT = struct.Struct("<BQHIQQ")
_INDEX_DTYPE = np.dtype([("t", "<u8"), ("offset", "<u8")])
_NO_START = 2**63 - 1


@dataclass
class RecordRun:
    """MCAP Message records in write order: `data` holds them back to back; message i
    starts at byte `starts[i]` and is on channel `channels[i]` with log time `times[i]`
    (publish time = log time, sequence 0: what rosbags writes)."""

    data: np.ndarray  # uint8
    starts: np.ndarray  # int64 (M,)
    channels: np.ndarray  # int64 (M,)
    times: np.ndarray  # int64 (M,) ns

    def __len__(self) -> int:
        return len(self.starts)

    @property
    def ends(self) -> np.ndarray:
        return np.append(self.starts[1:], len(self.data))

    @classmethod
    def empty(cls) -> RecordRun:
        z = np.zeros(0, np.int64)
        return cls(np.zeros(0, np.uint8), z, z, z)

    @classmethod
    def from_messages(cls, messages: Sequence[tuple[int, int, bytes]]) -> RecordRun:
        """Records of (channel id, log time ns, payload) messages, one by one."""
        if not messages:
            return cls.empty()
        pack = _HEAD_STRUCT.pack
        blob = b"".join([part for cid, t, data in messages
                         for part in (pack(_OP_MESSAGE, 22 + len(data), cid, 0, t, t), data)])
        sizes = np.array([len(m[2]) for m in messages], np.int64) + _HEAD
        starts = np.zeros(len(messages), np.int64)
        np.cumsum(sizes[:-1], out=starts[1:])
        return cls(np.frombuffer(blob, np.uint8), starts,
                   np.array([m[0] for m in messages], np.int64),
                   np.array([m[1] for m in messages], np.int64))

    @classmethod
    def interleaved(cls, blocks: Sequence[tuple[int, np.ndarray, Any]]) -> RecordRun:
        """Tick-major records of equally long fixed-size blocks: for k = 0..n-1, message k of
        each block in the given order. A block is (channel id, log times (n,), payloads):
        (n, size) uint8, or an object with `size` and `encode_into(times, out)` that writes
        its (n, size) bytes in place (`runbag.Encoded`)."""
        if not blocks:
            return cls.empty()
        n = len(blocks[0][1])
        widths = [_HEAD + _width(p) for _, _, p in blocks]
        tick = sum(widths)
        out = np.empty((n, tick), np.uint8)
        col = 0
        cols = []
        for (cid, times, payload), w in zip(blocks, widths):
            if len(times) != n:
                raise ValueError("interleaved blocks must have the same number of messages")
            head = np.zeros(n, _HEAD_DTYPE)
            head["op"] = _OP_MESSAGE
            head["length"] = w - 9
            head["channel"] = cid
            head["log"] = times
            head["publish"] = times
            out[:, col:col + _HEAD] = head.view(np.uint8).reshape(n, _HEAD)
            if isinstance(payload, np.ndarray):
                out[:, col + _HEAD:col + w] = payload
            else:  # encoded straight into the records
                payload.encode_into(times, out[:, col + _HEAD:col + w])
            cols.append(col)
            col += w
        starts = (np.arange(n, dtype=np.int64)[:, None] * tick
                  + np.array(cols, np.int64)[None, :]).ravel()
        channels = np.tile(np.array([b[0] for b in blocks], np.int64), n)
        times = np.stack([np.asarray(b[1], np.int64) for b in blocks], axis=1).ravel()
        return cls(out.reshape(-1), starts, channels, times)

    def slice(self, i: int, j: int) -> RecordRun:
        """Messages i..j-1, their bytes rebased to start at 0."""
        if i >= j:
            return RecordRun.empty()
        lo = int(self.starts[i])
        hi = int(self.starts[j]) if j < len(self.starts) else len(self.data)
        return RecordRun(self.data[lo:hi], self.starts[i:j] - lo, self.channels[i:j],
                         self.times[i:j])


def _width(payload: Any) -> int:
    """Bytes per message of a block's payload: (n, size) uint8, or an encoder (`size`,
    `encode_into(times, out)`)."""
    if isinstance(payload, np.ndarray):
        return int(payload.shape[1])
    return int(payload.size)


class ChunkSink:
    """Appends RecordRuns to an open rosbags MCAP `Writer`, chunked as rosbags chunks.

    Messages appended here go into rosbags' open chunk buffer (after whatever schema and
    channel records it already holds); their index is kept here. Call `close_chunk` before
    `Writer.close()` (rosbags would write the chunk without the index kept here).
    """

    def __init__(self, writer: object) -> None:
        self._writer = writer
        self._storage = writer.storage  # type: ignore[attr-defined]
        for attr in ("bio", "chunk", "chunks", "channel_stats"):
            if not hasattr(self._storage, attr):
                raise RuntimeError(f"rosbags MCAP storage has no {attr!r}: mill_bringup."
                                   "mcap_chunks needs updating for this rosbags version")
        self._pending: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # cid, t, offset

    @property
    def has_messages(self) -> bool:
        """True if the open chunk holds messages appended here."""
        return bool(self._pending)

    def append(self, run: RecordRun) -> None:
        """Write the messages in order, closing chunks where rosbags would."""
        m = len(run)
        if not m:
            return
        self._account(run)
        ends = run.ends
        pos = 0
        while pos < m:
            held = self._storage.chunk.bio.tell()
            base = int(run.starts[pos])
            j = int(np.searchsorted(ends, base + CHUNK_LIMIT - held, side="right"))
            last = min(j, m - 1)
            part = run.slice(pos, last + 1)
            if j < m:  # a full chunk: written straight from the record arrays
                self._pending.append((part.channels, part.times, part.starts + held))
                self._close(part.data)
            else:
                self._put(part, held)
            pos = last + 1

    def _account(self, run: RecordRun) -> None:
        """The counts and times rosbags' Writer and storage keep per message."""
        w, s = self._writer, self._storage
        cids, counts = np.unique(run.channels, return_counts=True)
        for cid, n in zip(cids.tolist(), counts.tolist()):
            w.counts[cid] += n  # type: ignore[attr-defined]
            s.channel_stats[cid] += n
        lo, hi = int(run.times.min()), int(run.times.max())
        w.min_timestamp = min(w.min_timestamp, lo)  # type: ignore[attr-defined]
        w.max_timestamp = max(w.max_timestamp, hi)  # type: ignore[attr-defined]
        s.message_start_time = min(s.message_start_time, lo)
        s.message_end_time = max(s.message_end_time, hi)

    def _put(self, run: RecordRun, held: int) -> None:
        self._storage.chunk.bio.write(run.data.tobytes())
        self._pending.append((run.channels, run.times, run.starts + held))

    def close_chunk(self) -> None:
        """Close the open chunk (as `McapWriter.close_chunk`) if it holds messages."""
        if self._pending:
            self._close(None)

    def _close(self, tail: np.ndarray | None) -> None:
        """Write the open chunk's records, then `tail` (records not copied into it), as one
        Chunk record with its MessageIndex records; note its ChunkIndex."""
        s = self._storage
        cids = np.concatenate([p[0] for p in self._pending])
        times = np.concatenate([p[1] for p in self._pending])
        offsets = np.concatenate([p[2] for p in self._pending])
        self._pending = []
        body = s.chunk.bio.getbuffer()
        size = len(body) + (len(tail) if tail is not None else 0)
        start, end = int(times.min()), int(times.max())
        head = struct.pack("<QQQII", start, end, size, 0, 0) + struct.pack("<Q", size)
        f = s.bio
        chunk_start = f.tell()
        f.write(struct.pack("<BQ", _OP_CHUNK, len(head) + size))
        f.write(head)
        f.write(body)
        del body
        if tail is not None:
            f.write(np.ascontiguousarray(tail).data)
        chunk_end = f.tell()
        uniq, first = np.unique(cids, return_index=True)
        index_offsets = []
        for cid in uniq[np.argsort(first)].tolist():
            mask = cids == cid
            entries = np.empty(int(mask.sum()), _INDEX_DTYPE)
            entries["t"] = times[mask]
            entries["offset"] = offsets[mask]
            raw = entries.tobytes()
            index_offsets.append((cid, f.tell()))
            f.write(struct.pack("<BQHI", _OP_MESSAGE_INDEX, 6 + len(raw), cid, len(raw)))
            f.write(raw)
        rec = BytesIO()
        rec.write(struct.pack("<QQQQI", start, end, chunk_start, chunk_end - chunk_start,
                              len(index_offsets) * 10))
        for cid, off in index_offsets:
            rec.write(struct.pack("<HQ", cid, off))
        rec.write(struct.pack("<QIQQ", f.tell() - chunk_end, 0, size, size))
        s.chunks.append(rec)
        s.chunk = type(s.chunk)(_NO_START, 0, BytesIO(), type(s.chunk.msgs)(list))


_YAML_LOCK = threading.Lock()


@contextlib.contextmanager
def fast_yaml() -> Iterator[None]:
    """Inside the block rosbags' writer emits its YAML (each channel's offered QoS
    profiles in `add_connection`, metadata.yaml and the MCAP metadata record in `close`)
    through `bagmeta.FastSafeYAML`: the same bytes without ruamel's emitter, which took
    about 0.05 s per bag. (Another thread's rosbags writer in the meantime gets the same
    bytes too.)"""
    from rosbags.rosbag2 import writer as rosbags_writer

    from mill_bag.bagmeta import FastSafeYAML

    names = vars(rosbags_writer)  # the module's globals, where its functions look YAML up
    with _YAML_LOCK:
        original = names.get("YAML")
        if not isinstance(original, type) or original.__name__ != "YAML":
            raise RuntimeError("rosbags.rosbag2.writer.YAML is not ruamel's YAML: "
                               "mill_bag.mcap_chunks.fast_yaml needs updating")
        names["YAML"] = FastSafeYAML
        try:
            yield
        finally:
            names["YAML"] = original
