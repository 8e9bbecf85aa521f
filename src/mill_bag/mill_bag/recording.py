"""Crash-tolerant recording of serialized (CDR) contract messages to a rosbag2 MCAP directory.

`BagRecorder` is the storage half of the graph's `recorder` node: it writes raw CDR bytes
(as a `raw=True` subscription delivers them) through rosbags' `Writer`, with the header
stamp as log time (`stamp_of_cdr`). rosbags' MCAP storage keeps the open chunk (up to 1 MiB)
in memory and writes the summary, footer and metadata.yaml only on close, so a killed
recorder would lose the open chunk and leave an unreadable bag. The recorder therefore closes
the pending chunk and flushes it to the OS at least every `flush_period_s` of wall time or
`flush_messages` messages, and `recover` turns such a killed bag into a valid one, keeping
every message of every complete chunk (`recovery` holds that half).

Messages are queued and go into the MCAP file in bulk (`mcap_chunks`: the records and chunks
rosbags writes, byte for byte, without its per-message cost); `write_ticks` writes many ticks
of fixed-layout messages at once (`mill_common.wire`). The rosbags internals this relies on
(rosbags 0.11) are touched in `mcap_chunks` only.
"""

from __future__ import annotations

import os
import shutil
import struct
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, BinaryIO, Literal

import numpy as np
from rosbags.interfaces import Nodetype, Qos
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from mill_bag import bagio, bagqos
from mill_bag.mcap_chunks import CHUNK_LIMIT, ChunkSink, RecordRun, fast_yaml
from mill_bag.msgdefs import connection_info
from mill_common import contract as c

__all__ = ["FAULT_LINE", "BagRecorder", "fault_line", "fsync_path", "header_stamped",
           "stamp_of_cdr"]

FAULT_LINE = "fault recorded: "  # the recorder node's log line for each /mill/fault written


def fault_line(code: str, axis: str, t_ns: int, detail: str) -> str:
    """The log line a recorder writes per recorded fault (the graph runner reads it)."""
    return f"{FAULT_LINE}{code} {axis or '-'} {t_ns}: {detail}"

# queued messages go into the open chunk every this many: a real-time loop that records
# (the manager, a composed graph) then never spends more than about 0.2 ms at once on it
_DRAIN_MESSAGES = 200
_CDR_LE = b"\x00\x01"
_STAMP = struct.Struct("<iI")  # builtin_interfaces/Time: int32 sec, uint32 nanosec
_STAMPED_FIRST = ("std_msgs/msg/Header", "builtin_interfaces/msg/Time")


def stamp_of_cdr(data: bytes | memoryview) -> int:
    """Header stamp in ns of a serialized message whose first field is a std_msgs/Header
    (or a builtin_interfaces/Time, e.g. rosgraph_msgs/Clock).

    Expects little-endian CDR (encapsulation 0x00 0x01): after the 4-byte encapsulation
    header come int32 sec and uint32 nanosec. Raises ValueError on anything else.
    """
    if len(data) < 4 + _STAMP.size:
        raise ValueError(f"CDR message too short for a header stamp ({len(data)} bytes)")
    if bytes(data[:2]) != _CDR_LE:
        raise ValueError(f"not little-endian CDR: encapsulation {bytes(data[:2]).hex()}")
    sec, nanosec = _STAMP.unpack_from(data, 4)
    if sec < 0 or nanosec >= 1_000_000_000:
        raise ValueError(f"invalid header stamp sec={sec} nanosec={nanosec}")
    return sec * 1_000_000_000 + nanosec


def header_stamped(msgtype: str, typestore: Typestore | None = None) -> bool:
    """True if `msgtype`'s first field is a std_msgs/Header or a builtin_interfaces/Time,
    i.e. `stamp_of_cdr` applies to its messages."""
    ts = typestore or bagio.typestore()
    fields = ts.fielddefs[msgtype][1]
    if not fields:
        return False
    _, (kind, detail) = fields[0]
    return kind == Nodetype.NAME and detail in _STAMPED_FIRST


class _Fsyncer:
    """Runs os.fsync(fd) on request in a daemon thread, so a slow disk (fsync stalls of tens
    of ms were measured here) never blocks the writing thread."""

    def __init__(self, fd: int) -> None:
        self._fd = fd
        self._wake = threading.Event()
        self._stop = False
        self.error: OSError | None = None
        self._thread = threading.Thread(target=self._run, name="bag-fsync", daemon=True)
        self._thread.start()

    def request(self) -> None:
        self._wake.set()

    def _run(self) -> None:
        while True:
            self._wake.wait()
            self._wake.clear()
            if self._stop:
                return
            try:
                os.fsync(self._fd)
            except OSError as exc:  # reported by the next flush
                self.error = exc

    def stop(self) -> None:
        """Stop the thread (after a last pending fsync, if any); call before closing fd."""
        self._stop = True
        self._wake.set()
        self._thread.join()


def fsync_path(path: Path) -> None:
    """fsync a file or directory by path (durability of a closed file and of renames)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class BagRecorder:
    """A rosbag2 MCAP directory fed with serialized CDR messages, durable up to the last flush.

    At least every `flush_period_s` seconds of wall time (checked on each `write` and on
    `flush_if_due`, which a node should also call from a timer so that a quiet graph still
    gets flushed) or every `flush_messages` messages, whichever first, the pending MCAP chunk
    is closed and written to the OS, then fsynced (`fsync="thread"`: in a background thread;
    `"inline"`: before `write` returns; `"off"`: not at all, which still survives SIGKILL but
    not a power loss). After a SIGKILL, `recover(path)` restores everything up to the last
    flush. Not thread-safe: call from one thread (an rclpy callback group) only.
    """

    def __init__(
        self,
        path: str | Path,
        topics: Sequence[c.Topic] = (),
        *,
        flush_period_s: float = 0.5,
        flush_messages: int = 5000,
        fsync: Literal["thread", "inline", "off"] = "thread",
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if not flush_period_s > 0:
            raise ValueError(f"flush_period_s must be > 0 s, got {flush_period_s}")
        if flush_messages < 1:
            raise ValueError(f"flush_messages must be >= 1, got {flush_messages}")
        if fsync not in ("thread", "inline", "off"):
            raise ValueError(f"fsync must be 'thread', 'inline' or 'off', got {fsync!r}")
        self.path = Path(path)
        self.flush_period_s = flush_period_s
        self.flush_messages = flush_messages
        self.counts: dict[str, int] = {}
        """Messages written per topic (including the not yet flushed ones)."""
        self.durable_counts: dict[str, int] = {}
        """Messages per topic written to the OS by the last flush (survive a SIGKILL)."""
        self.flushes = 0
        self._clock = clock
        self._fsync_mode = fsync
        self._conns: dict = {}
        self._local_ts: Typestore | None = None
        self._closed = False
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._file = self._storage_file()
        self._sink = ChunkSink(self._writer)
        self._queue: list[tuple[int, int, bytes]] = []  # written, not yet in the chunk
        self._fsyncer = _Fsyncer(self._file.fileno()) if fsync == "thread" else None
        self._pending = 0
        self._last_flush = clock()
        try:
            for topic in topics:
                self.add_topic(topic.name, topic.msgtype)
        except BaseException:  # nothing recorded yet: leave no half-made bag behind
            if self._fsyncer is not None:
                self._fsyncer.stop()
            self._writer.abort()
            shutil.rmtree(self.path, ignore_errors=True)
            raise

    # -- rosbags internals, in one place -------------------------------------------------

    def _storage_file(self) -> BinaryIO:
        """The open MCAP file object of rosbags' MCAP storage (`Writer.storage.bio`);
        checks that the storage has the internals `_flush_storage` needs."""
        storage: Any = self._writer.storage  # rosbags' McapWriter (untyped internals)
        for attr in ("bio", "chunk", "close_chunk"):
            if not hasattr(storage, attr):
                raise RuntimeError(
                    f"rosbags MCAP storage {type(storage).__name__} has no {attr!r}: "
                    "BagRecorder._flush_storage needs updating for this rosbags version")
        return storage.bio

    def _flush_storage(self) -> None:
        """Write the pending MCAP chunk to the file and the file's buffer to the OS.

        The open chunk is closed only when it holds a message (an empty chunk would carry an
        invalid time range); schema and channel records also go into the open chunk, so a
        topic without messages yet is not durable.
        """
        self._drain_queue()
        self._sink.close_chunk()
        self._file.flush()

    def _drain_queue(self) -> None:
        """Move the queued messages into the open chunk (in bulk, chunked as rosbags)."""
        if self._queue:
            self._sink.append(RecordRun.from_messages(self._queue))
            self._queue = []

    # -- public API -----------------------------------------------------------------------

    def add_topic(self, name: str, msgtype: str, msgdef: str | None = None,
                  offered_qos: Sequence[Qos] | None = None) -> None:
        """Register a topic. Types known to `bagio.typestore()` (Jazzy + mill_msgs from
        their .msg files) need no `msgdef`; otherwise pass the type's .msg text (nested
        non-Jazzy types must already be known). `offered_qos` goes into metadata.yaml's
        `offered_qos_profiles`; None: what the graph offers on a contract topic
        (`bagqos.contract_qos`), none on another."""
        if self._closed:
            raise RuntimeError(f"{self.path}: recorder is closed")
        if name in self._conns:
            raise ValueError(f"topic {name} already added")
        if msgdef is not None:
            ts = bagio.typestore()
            if self._local_ts is None:
                self._local_ts = get_typestore(Stores.EMPTY)
                self._local_ts.register(ts.fielddefs)
            ts = self._local_ts
            ts.register(get_types_from_msg(msgdef, msgtype))
            full, rihs01 = ts.generate_msgdef(msgtype, ros_version=2)[0], ts.hash_rihs01(msgtype)
        else:
            try:
                full, rihs01 = connection_info(msgtype)  # cached: no typestore per run
            except KeyError:
                raise ValueError(f"unknown message type {msgtype} for {name}: pass msgdef"
                                 ) from None
        self._drain_queue()  # the channel record goes after the messages written so far
        if offered_qos is None:
            known = c.CONTRACT_TOPICS.get(name)
            offered_qos = bagqos.contract_qos(known) if known is not None else []
        with fast_yaml():  # rosbags' add_connection, its QoS YAML without ruamel's emitter
            self._conns[name] = self._writer.add_connection(name, msgtype, msgdef=full,
                                                            rihs01=rihs01,
                                                            offered_qos_profiles=offered_qos)
        self.counts[name] = 0
        self.durable_counts[name] = 0

    def write(self, topic: str, t_ns: int, data: bytes | memoryview) -> None:
        """Write one serialized message with log time `t_ns` (ns; use `stamp_of_cdr(data)`
        for header-stamped messages); flushes when due. (The recorder node calls this ten
        times per tick: kept to a queue append and two counters.)"""
        if self._closed:
            raise RuntimeError(f"{self.path}: recorder is closed")
        conn = self._conns.get(topic)
        if conn is None:
            raise KeyError(f"topic {topic} was not added to the recorder")
        queue = self._queue
        queue.append((conn.id, t_ns, data if type(data) is bytes else bytes(data)))
        self.counts[topic] += 1
        self._pending += 1
        if len(queue) >= _DRAIN_MESSAGES:  # into the chunk in small steps: a flush stays short
            self._drain_queue()
        if (self._pending >= self.flush_messages
                or self._clock() - self._last_flush >= self.flush_period_s):
            self.flush()

    def write_ticks(self, stamps_ns: np.ndarray, payloads: Sequence[tuple[str, Any]]) -> None:
        """Write many ticks at once: for each tick k, in the order given, one message per
        topic with log time `stamps_ns[k]` and payload row k of that topic's (n, size) uint8
        array (`mill_common.wire.Layout.encode`; or a `runbag.Encoded`, encoded in place).
        The bytes equal n rounds of `write` calls; the flush rules are checked after the
        block."""
        if self._closed:
            raise RuntimeError(f"{self.path}: recorder is closed")
        missing = [t for t, _ in payloads if t not in self._conns]
        if missing:
            raise KeyError(f"topics {missing} were not added to the recorder")
        self._drain_queue()
        stamps = np.asarray(stamps_ns, np.int64)
        # about one MCAP chunk of ticks at a time: buffers of ~1 MiB, whatever the call size
        tick_bytes = sum(31 + (p.shape[1] if isinstance(p, np.ndarray) else p.size)
                         for _, p in payloads)
        step = max(1, CHUNK_LIMIT // max(tick_bytes, 1))
        for k in range(0, len(stamps), step):
            rows = slice(k, k + step)
            self._sink.append(RecordRun.interleaved(
                [(self._conns[t].id, stamps[rows], p[rows]) for t, p in payloads]))
        for t, _ in payloads:
            self.counts[t] += len(stamps)
        self._pending += len(stamps) * len(payloads)
        if self._pending >= self.flush_messages:
            self.flush()
        else:
            self.flush_if_due()

    def flush_if_due(self) -> bool:
        """Flush if `flush_period_s` has passed since the last flush; True if it flushed."""
        if self._closed or self._clock() - self._last_flush < self.flush_period_s:
            return False
        self.flush()
        return True

    def flush(self) -> None:
        """Close the pending chunk, write it to the OS and (per `fsync`) to the disk."""
        if self._closed:
            return
        if self._fsyncer is not None and self._fsyncer.error is not None:
            raise self._fsyncer.error
        if self._pending:
            self._flush_storage()
            if self._fsyncer is not None:
                self._fsyncer.request()
            elif self._fsync_mode == "inline":
                os.fsync(self._file.fileno())
            self.durable_counts = dict(self.counts)
            self.flushes += 1
            self._pending = 0
        self._last_flush = self._clock()

    def close(self) -> None:
        """Write the last chunk, the MCAP summary and footer and metadata.yaml, and fsync
        them. Idempotent."""
        if self._closed:
            return
        self._closed = True
        if self._fsyncer is not None:
            self._fsyncer.stop()
        mcap_path = Path(self._file.name)
        self._drain_queue()
        self._sink.close_chunk()
        with fast_yaml():  # rosbags' close: metadata.yaml without ruamel's emitter
            self._writer.close()
        self.durable_counts = dict(self.counts)
        if self._fsync_mode != "off":
            fsync_path(mcap_path)
            fsync_path(self.path / "metadata.yaml")
            fsync_path(self.path)

    @property
    def closed(self) -> bool:
        return self._closed

    def __enter__(self) -> BagRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        # Close (not abort) also on an exception: what was recorded stays readable.
        self.close()
