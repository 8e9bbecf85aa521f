"""Recovery of a killed run's bag: in place, or from a killed millctl's staging directory.

`recover(bagdir)` makes a rosbag2 MCAP directory whose recorder was killed (no summary, no
footer, no metadata.yaml) readable, keeping every message of every complete chunk (the
recorder flushes at least every 0.5 s: see `recording`). `recover_destination(dest)` is what
`millctl recover DEST` does: a bag at DEST is recovered in place; with none there (or a
complete one), the newest staged run of that name (`.DEST.tmp-*`, left by a SIGKILL of
millctl) is recovered if needed and moved into place (`DEST`, or `DEST.recovered-N` beside a
bag already there), the node logs with it (`run_files/`).
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path

from mcap.data_stream import ReadDataStream
from mcap.records import Channel, Chunk, Message, Schema
from mcap.stream_reader import breakup_chunk
from rosbags.interfaces import Connection, Qos
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore

from mill_bag.output import (
    OutputError,
    StagedRun,
    check_names,
    destination_lock,
    staged_runs,
    stale_staged_runs,
)
from mill_bag.recording import fsync_path
from mill_common.console import shown

__all__ = ["BagComplete", "RecoverError", "RecoverResult", "Recovered", "recover",
           "recover_destination"]

_MAGIC = b"\x89MCAP0\r\n"

# MCAP opcodes (https://mcap.dev/spec)
_OP_FOOTER = 0x02
_OP_SCHEMA = 0x03
_OP_CHANNEL = 0x04
_OP_MESSAGE = 0x05
_OP_CHUNK = 0x06
_OP_DATA_END = 0x0F


class RecoverError(OutputError):
    """A path `recover` cannot work on (not a bag directory, not MCAP): one line."""


class BagComplete(RecoverError):
    """The bag is complete: nothing to recover."""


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
        if self.start_ns is None or self.end_ns is None:
            return 0.0
        return (self.end_ns - self.start_ns) / 1e9


def _mcap_file(bagdir: Path) -> Path:
    if bagdir.is_symlink():
        raise RecoverError(f"{shown(bagdir)} is a symbolic link: give the bag directory "
                           "itself")
    if not bagdir.exists():
        raise RecoverError(f"no such bag directory: {shown(bagdir)}")
    if not bagdir.is_dir():
        raise RecoverError(f"not a rosbag2 directory: {shown(bagdir)} is a file")
    files = sorted(bagdir.glob("*.mcap"))
    if len(files) != 1 or files[0].is_symlink() or not files[0].is_file():
        raise RecoverError(f"not a single-file rosbag2 MCAP directory ({len(files)} *.mcap "
                           f"files): {shown(bagdir)}")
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
            raise RecoverError(f"not an MCAP file (bad magic): {mcap_path}")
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
    raise RecoverError(f"schema {schema.name}: unsupported encoding {schema.encoding!r}")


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

    Raises RecoverError if `bagdir` is not a single-file MCAP bag directory, and
    BagComplete ("bag is complete, nothing to recover") if metadata.yaml exists and the
    MCAP file has its footer.
    """
    bagdir = Path(bagdir).absolute()
    mcap_path = _mcap_file(bagdir)
    if (bagdir / "metadata.yaml").is_file() and _is_complete(mcap_path):
        raise BagComplete(f"{shown(bagdir)}: bag is complete, nothing to recover")

    work = bagdir.parent / f".{bagdir.name}.recover-new"
    old = bagdir.parent / f".{bagdir.name}.recover-old"
    for p in (work, old):
        if p.exists():
            raise RecoverError(f"{shown(p)} exists (an interrupted recovery?); inspect and remove")
    work.mkdir()
    newbag = work / bagdir.name
    try:
        copy = _Rewriter(newbag)
        good_end, reason = copy.scan(mcap_path)
        fsync_path(newbag / f"{newbag.name}.mcap")
        fsync_path(newbag / "metadata.yaml")
        fsync_path(newbag)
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
    fsync_path(bagdir)
    fsync_path(bagdir.parent)
    return RecoverResult(
        path=bagdir, counts=copy.counts, start_ns=copy.start_ns, end_ns=copy.end_ns,
        broken_path=broken, discarded_bytes=broken.stat().st_size - good_end,
        stop_reason=reason, types=copy.types, skipped_topics=copy.skipped)


class _Rewriter:
    """The readable records of a (possibly truncated) MCAP file into a new rosbag2 bag:
    connections with their schemas, definitions and QoS, messages at their log times."""

    def __init__(self, newbag: Path) -> None:
        self.writer = Writer(newbag, version=9, storage_plugin=StoragePlugin.MCAP)
        self.writer.open()
        self._ts = get_typestore(Stores.EMPTY)  # for the type hashes (RIHS01) of the schemas
        self._schemas: dict[int, Schema] = {}
        self._conns: dict[int, Connection] = {}
        self._topic_of: dict[int, str] = {}
        self.counts: dict[str, int] = {}  # topic -> messages written
        self.types: dict[str, str] = {}  # topic -> msgtype
        self.skipped: list[str] = []  # schemaless channels
        self.start_ns: int | None = None
        self.end_ns: int | None = None

    def scan(self, mcap_path: Path) -> tuple[int, str]:
        """Copy every record `_scan` yields, close the bag; (end offset of the last complete
        record, why the scan stopped)."""
        scan = _scan(mcap_path)
        while True:
            try:
                rec = next(scan)
            except StopIteration as stop:
                self.writer.close()
                return stop.value
            if isinstance(rec, Message):
                self._message(rec)
            elif isinstance(rec, Schema):
                self._schemas[rec.id] = rec
            elif isinstance(rec, Channel) and rec.id not in self._conns:
                self._channel(rec)

    def _message(self, rec: Message) -> None:
        conn = self._conns.get(rec.channel_id)
        if conn is None:
            return  # a message of an unknown channel: not readable anyway
        self.writer.write(conn, rec.log_time, rec.data)
        self.counts[self._topic_of[rec.channel_id]] += 1
        t = rec.log_time
        self.start_ns = t if self.start_ns is None else min(self.start_ns, t)
        self.end_ns = t if self.end_ns is None else max(self.end_ns, t)

    def _channel(self, rec: Channel) -> None:
        schema = self._schemas.get(rec.schema_id)
        if schema is None:  # schemaless: no rosbag2 connection possible
            self.skipped.append(rec.topic)
            return
        if schema.name not in self._ts.fielddefs:
            self._ts.register(_types_of(schema))
        self._conns[rec.id] = self.writer.add_connection(
            rec.topic, schema.name, msgdef=schema.data.decode(),
            rihs01=self._ts.hash_rihs01(schema.name),
            serialization_format=rec.message_encoding, offered_qos_profiles=_qos(rec))
        self._topic_of[rec.id] = rec.topic
        self.counts.setdefault(rec.topic, 0)
        self.types[rec.topic] = schema.name


@dataclass
class Recovered:
    """What `recover_destination` did: the bag's new place, and the scan (None when the
    staged bag was complete and only moved)."""

    path: Path
    result: RecoverResult | None
    staged_from: Path | None  # the staging directory it came from (None: in place)


def _free_name(final: Path) -> Path:
    if not final.exists():
        return final
    n = 1
    while (p := final.parent / f"{final.name}.recovered-{n}").exists():
        n += 1
    return p


def _restore_staged(staged: StagedRun) -> Recovered:
    bag = staged.bag
    result = None
    try:
        result = recover(bag)
    except BagComplete:
        pass  # the recorder closed its bag; millctl died before moving it into place
    target = _free_name(staged.final)
    rest = [p for p in staged.stage.iterdir() if p.name != bag.name]
    if rest:
        keep = bag / "run_files"
        keep.mkdir()
        for p in rest:
            p.rename(keep / p.name)
    bag.rename(target)
    staged.stage.rmdir()
    fsync_path(target.parent)
    return Recovered(target, result, staged.stage)


def recover_destination(dest: str | Path) -> Recovered:
    """`millctl recover DEST`: recover the bag at DEST in place, or, when DEST holds no bag
    to recover, the newest staged run of that name (see the module docstring)."""
    dest = check_names(dest, "BAGDIR")
    if dest.is_symlink():
        raise RecoverError(f"{shown(dest)} is a symbolic link: give the bag directory itself")
    if dest.exists() and not dest.is_dir():
        raise RecoverError(f"not a rosbag2 directory: {shown(dest)} is a file")
    if not dest.parent.is_dir():  # nothing to recover there, and nothing is made
        raise RecoverError(f"no such bag directory: {shown(dest)} ({shown(dest.parent)} is "
                           "no directory)")
    with destination_lock(dest):
        staged = [s for s in staged_runs(dest) if s.bag.is_dir() and any(s.bag.glob("*.mcap"))]
        if dest.is_dir():
            try:
                return Recovered(dest, recover(dest), None)
            except BagComplete:
                if not staged:
                    raise
        if not staged:
            raise RecoverError(f"no such bag directory: {shown(dest)} (and no staged run of "
                               "that name beside it)")
        return _restore_staged(staged[-1])


def recovered_document(rec: Recovered) -> dict:
    """`millctl recover`'s report: where the bag went, what the scan kept (JSON-ready)."""
    res = rec.result
    doc: dict = {"bag": str(rec.path), "staged_from": str(rec.staged_from or "") or None}
    if res is not None:
        doc.update({"counts": res.counts, "duration_s": res.duration_s,
                    "stop_reason": res.stop_reason, "discarded_bytes": res.discarded_bytes,
                    "broken_file": str(res.broken_path)})
        n = sum(res.counts.values())
        what = (f"recovered {n} messages on {len(res.counts)} topics, {res.duration_s:.3f} s "
                f"of log time, into {rec.path} (scan stopped: {res.stop_reason}; original "
                f"kept as {res.broken_path.name})")
    else:
        what = f"the staged bag was complete; moved into {rec.path}"
    if rec.staged_from is not None:
        what += f"; from the staged run {rec.staged_from.name} of a killed millctl"
    doc["message"] = what
    return doc


def list_stale(parent: Path, as_json: bool) -> int:
    """`millctl recover --list [DIR]`: the staging directories killed runs left in DIR
    (RecoverError if DIR is no directory)."""
    import json

    if not parent.is_dir():
        what = "not a directory" if parent.exists() or parent.is_symlink() else \
            "no such directory"
        raise RecoverError(f"recover --list: {what}: {shown(parent)}")
    stale = stale_staged_runs(parent)
    if as_json:
        print(json.dumps([{"staging": str(s.stage), "destination": str(s.final),
                           "has_bag": s.bag.is_dir() and any(s.bag.glob("*.mcap"))}
                          for s in stale], indent=2))
    elif not stale:
        print(f"no stale staging directories in {shown(parent)}")
    else:
        for s in stale:
            print(f"stale: {s.describe()}")
    return 0
