"""Crash-tolerant recording of serialized (CDR) contract messages to a rosbag2 MCAP directory.

`BagRecorder` is the storage half of the graph's `recorder` node: it writes raw CDR bytes
(as a `raw=True` subscription delivers them) through rosbags' `Writer`, with the header
stamp as log time (`stamp_of_cdr`). rosbags' MCAP storage keeps the open chunk (up to 1 MiB)
in memory and writes the summary, footer and metadata.yaml only on close, so a killed
recorder would lose the open chunk and leave an unreadable bag. The recorder therefore closes
the pending chunk and flushes it to the OS at least every `flush_period_s` of wall time or
`flush_messages` messages, and `recover` turns such a killed bag into a valid one, keeping
every message of every complete chunk.

Messages are queued and go into the MCAP file in bulk (`mcap_chunks`: the records and chunks
rosbags writes, byte for byte, without its per-message cost); `write_ticks` writes many ticks
of fixed-layout messages at once (`cdrlayout`). The rosbags internals this relies on
(rosbags 0.11) are touched in `mcap_chunks` only.
"""

from __future__ import annotations

import os
import shutil
import struct
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import Literal

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.records import Channel, Chunk, Message, Schema
from mcap.stream_reader import breakup_chunk
from rosbags.interfaces import Nodetype, Qos
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from mill_bringup import bagio, bagqos
from mill_bringup.mcap_chunks import ChunkSink, RecordRun
from mill_bringup.msgdefs import connection_info
from mill_common import contract as c

__all__ = [
    "BagRecorder",
    "RecoverResult",
    "header_stamped",
    "recover",
    "stamp_of_cdr",
]

_CDR_LE = b"\x00\x01"
_STAMP = struct.Struct("<iI")  # builtin_interfaces/Time: int32 sec, uint32 nanosec
_MAGIC = b"\x89MCAP0\r\n"
_STAMPED_FIRST = ("std_msgs/msg/Header", "builtin_interfaces/msg/Time")

# MCAP opcodes (https://mcap.dev/spec)
_OP_FOOTER = 0x02
_OP_SCHEMA = 0x03
_OP_CHANNEL = 0x04
_OP_MESSAGE = 0x05
_OP_CHUNK = 0x06
_OP_DATA_END = 0x0F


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


def _fsync_path(path: Path) -> None:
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

    def _storage_file(self):
        """The open MCAP file object of rosbags' MCAP storage (`Writer.storage.bio`);
        checks that the storage has the internals `_flush_storage` needs."""
        storage = self._writer.storage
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
        self._writer.storage.bio.flush()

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
        self._conns[name] = self._writer.add_connection(name, msgtype, msgdef=full,
                                                        rihs01=rihs01,
                                                        offered_qos_profiles=offered_qos)
        self.counts[name] = 0
        self.durable_counts[name] = 0

    def write(self, topic: str, t_ns: int, data: bytes | memoryview) -> None:
        """Write one serialized message with log time `t_ns` (ns; use `stamp_of_cdr(data)`
        for header-stamped messages); flushes when due."""
        if self._closed:
            raise RuntimeError(f"{self.path}: recorder is closed")
        conn = self._conns.get(topic)
        if conn is None:
            raise KeyError(f"topic {topic} was not added to the recorder")
        self._queue.append((conn.id, t_ns, bytes(data)))
        self.counts[topic] += 1
        self._pending += 1
        if self._pending >= self.flush_messages:
            self.flush()
        else:
            self.flush_if_due()

    def write_ticks(self, stamps_ns: np.ndarray,
                    payloads: Sequence[tuple[str, np.ndarray]]) -> None:
        """Write many ticks at once: for each tick k, in the order given, one message per
        topic with log time `stamps_ns[k]` and payload row k of that topic's (n, size) uint8
        array (`cdrlayout.Layout.encode`). The bytes equal n rounds of `write` calls; the
        flush rules are checked after the block."""
        if self._closed:
            raise RuntimeError(f"{self.path}: recorder is closed")
        missing = [t for t, _ in payloads if t not in self._conns]
        if missing:
            raise KeyError(f"topics {missing} were not added to the recorder")
        self._drain_queue()
        stamps = np.asarray(stamps_ns, np.int64)
        self._sink.append(RecordRun.interleaved(
            [(self._conns[t].id, stamps, p) for t, p in payloads]))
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
        mcap_path = self._writer.storage.path
        self._drain_queue()
        self._sink.close_chunk()
        self._writer.close()
        self.durable_counts = dict(self.counts)
        if self._fsync_mode != "off":
            _fsync_path(mcap_path)
            _fsync_path(self.path / "metadata.yaml")
            _fsync_path(self.path)

    @property
    def closed(self) -> bool:
        return self._closed

    def __enter__(self) -> BagRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        # Close (not abort) also on an exception: what was recorded stays readable.
        self.close()


# -- recovery -------------------------------------------------------------------------------


@dataclass
class RecoverResult:
    """What `recover` restored. Times in ns (log times); `start_ns`/`end_ns` are None if no
    message was recovered."""

    path: Path
    counts: dict[str, int]
    start_ns: int | None
    end_ns: int | None
    broken_path: Path  # the original MCAP file, kept inside the recovered directory
    discarded_bytes: int  # bytes not scanned: a partly written tail (or a summary section)
    stop_reason: str  # why the scan stopped: 'end of file', 'truncated record', ...
    types: dict[str, str] = field(default_factory=dict)  # topic -> msgtype
    skipped_topics: list[str] = field(default_factory=list)  # schemaless channels (kept in
    # the .broken file only; rosbags never writes such channels)

    @property
    def duration_s(self) -> float:
        """Recovered time span in s."""
        return 0.0 if self.start_ns is None else (self.end_ns - self.start_ns) / 1e9


def _mcap_file(bagdir: Path) -> Path:
    if not bagdir.exists():
        raise FileNotFoundError(f"no such bag directory: {bagdir}")
    if not bagdir.is_dir():
        raise NotADirectoryError(f"not a rosbag2 directory: {bagdir}")
    files = sorted(bagdir.glob("*.mcap"))
    if len(files) != 1:
        raise ValueError(f"not a single-file rosbag2 MCAP directory ({len(files)} *.mcap "
                         f"files): {bagdir}")
    return files[0]


def _is_complete(mcap_path: Path) -> bool:
    """True if the MCAP file ends with its footer and closing magic."""
    size = mcap_path.stat().st_size
    if size < 2 * len(_MAGIC) + 29:
        return False
    with mcap_path.open("rb") as f:
        f.seek(size - len(_MAGIC) - 29)
        tail = f.read()
    return tail[0] == _OP_FOOTER and tail[-len(_MAGIC):] == _MAGIC


def _scan(mcap_path: Path):
    """Yield the Schema, Channel and Message records of a (possibly truncated) MCAP file in
    order, the messages of complete chunks only; finally return (end offset of the last
    complete record, stop reason)."""
    size = mcap_path.stat().st_size
    with mcap_path.open("rb") as f:
        if f.read(len(_MAGIC)) != _MAGIC:
            raise ValueError(f"not an MCAP file (bad magic): {mcap_path}")
        good = f.tell()
        while True:
            head = f.read(9)
            if not head:
                return good, "end of file"
            if len(head) < 9:
                return good, "truncated record"
            op, length = head[0], int.from_bytes(head[1:], "little")
            if length > size - f.tell():
                return good, "truncated record"
            body = f.read(length)
            if op in (_OP_DATA_END, _OP_FOOTER):
                return good, "data end"
            try:
                stream = ReadDataStream(BytesIO(body))
                if op == _OP_SCHEMA:
                    records = [Schema.read(stream)]
                elif op == _OP_CHANNEL:
                    records = [Channel.read(stream)]
                elif op == _OP_MESSAGE:
                    records = [Message.read(stream, length)]
                elif op == _OP_CHUNK:
                    records = breakup_chunk(Chunk.read(stream), validate_crc=True)
                else:
                    records = []
            except Exception as exc:  # a corrupt record: keep what came before it
                return good, f"corrupt record (opcode 0x{op:02x}): {exc}"
            yield from records
            good = f.tell()


def _types_of(schema: Schema) -> dict:
    """The parsed types (the type and its dependencies) of one MCAP schema, as AnyReader
    parses them."""
    text = schema.data.decode()
    if schema.encoding == "ros2msg":
        return get_types_from_msg(text, schema.name)
    if schema.encoding == "ros2idl":
        typs: dict = {}
        sep = "=" * 80 + "\n"
        parts = text.split(sep)[1:] if text.startswith(f"{sep}IDL: ") else [text]
        for part in parts:
            typs.update(get_types_from_idl(part.split("\n", 1)[1] if part.startswith("IDL: ")
                                           else part))
        return typs
    raise ValueError(f"schema {schema.name}: unsupported encoding {schema.encoding!r}")


def _qos(channel: Channel) -> list[Qos]:
    text = channel.metadata.get("offered_qos_profiles", "")
    if not text:
        return []
    from rosbags.rosbag2.metadata import parse_qos  # not re-exported by rosbags.rosbag2

    try:
        return parse_qos(text)
    except Exception:  # QoS is informative only; never fail a recovery on it
        return []


def recover(bagdir: str | Path) -> RecoverResult:
    """Make a killed recorder's rosbag2 MCAP directory readable again.

    Scans the MCAP file (no summary/footer, no metadata.yaml) record by record, keeps
    every message of every complete chunk (a trailing, partly written record is dropped),
    and writes a fresh rosbag2 MCAP bag with rosbags' Writer: same topics, types, message
    definitions, QoS and log times. The new bag is built beside the old one, then swapped in
    by renames; the original file is kept inside the new directory as `<name>.mcap.broken`
    (rosbag2 readers ignore it; delete it once the recovered bag is checked), so nothing
    readable is ever lost, even if the scan stopped at a corrupt record. During the swap the
    directory is absent for the time of two renames; an interruption there leaves both
    versions beside it as `.<name>.recover-*`.

    Raises FileNotFoundError / NotADirectoryError / ValueError if `bagdir` is not a
    single-file MCAP bag directory, and ValueError("bag is complete, nothing to recover")
    if metadata.yaml exists and the MCAP file has its footer.
    """
    bagdir = Path(bagdir).absolute()
    mcap_path = _mcap_file(bagdir)
    if (bagdir / "metadata.yaml").is_file() and _is_complete(mcap_path):
        raise ValueError(f"{bagdir}: bag is complete, nothing to recover")

    work = bagdir.parent / f".{bagdir.name}.recover-new"
    old = bagdir.parent / f".{bagdir.name}.recover-old"
    for p in (work, old):
        if p.exists():
            raise FileExistsError(f"{p} exists (an interrupted recovery?); inspect and remove")
    work.mkdir()
    newbag = work / bagdir.name
    counts: dict[str, int] = {}
    types: dict[str, str] = {}
    start_ns: int | None = None
    end_ns: int | None = None
    skipped: list[str] = []
    try:
        writer = Writer(newbag, version=9, storage_plugin=StoragePlugin.MCAP)
        writer.open()
        ts = get_typestore(Stores.EMPTY)  # for the type hashes (RIHS01) of the schemas
        schemas: dict[int, Schema] = {}
        conns: dict[int, object] = {}
        topic_of: dict[int, str] = {}
        scan = _scan(mcap_path)
        while True:
            try:
                rec = next(scan)
            except StopIteration as stop:
                good_end, reason = stop.value
                break
            if isinstance(rec, Message):
                conn = conns.get(rec.channel_id)
                if conn is None:
                    continue  # a message of an unknown channel: not readable anyway
                writer.write(conn, rec.log_time, rec.data)
                counts[topic_of[rec.channel_id]] += 1
                start_ns = rec.log_time if start_ns is None else min(start_ns, rec.log_time)
                end_ns = rec.log_time if end_ns is None else max(end_ns, rec.log_time)
            elif isinstance(rec, Schema):
                schemas[rec.id] = rec
            elif isinstance(rec, Channel) and rec.id not in conns:
                schema = schemas.get(rec.schema_id)
                if schema is None:  # schemaless: no rosbag2 connection possible
                    skipped.append(rec.topic)
                    continue
                if schema.name not in ts.fielddefs:
                    ts.register(_types_of(schema))
                conns[rec.id] = writer.add_connection(
                    rec.topic, schema.name, msgdef=schema.data.decode(),
                    rihs01=ts.hash_rihs01(schema.name),
                    serialization_format=rec.message_encoding, offered_qos_profiles=_qos(rec))
                topic_of[rec.id] = rec.topic
                counts.setdefault(rec.topic, 0)
                types[rec.topic] = schema.name
        writer.close()
        _fsync_path(newbag / f"{newbag.name}.mcap")
        _fsync_path(newbag / "metadata.yaml")
        _fsync_path(newbag)
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise

    # Swap: bagdir -> old, new -> bagdir, then the broken file into the new bag.
    bagdir.rename(old)
    newbag.rename(bagdir)
    broken = bagdir / f"{mcap_path.name}.broken"
    (old / mcap_path.name).rename(broken)
    for leftover in old.iterdir():  # e.g. a stray metadata.yaml.tmp: keep it, renamed
        leftover.rename(bagdir / f"{leftover.name}.broken")
    old.rmdir()
    work.rmdir()
    _fsync_path(bagdir)
    _fsync_path(bagdir.parent)
    return RecoverResult(
        path=bagdir, counts=counts, start_ns=start_ns, end_ns=end_ns, broken_path=broken,
        discarded_bytes=broken.stat().st_size - good_end, stop_reason=reason, types=types,
        skipped_topics=skipped)
