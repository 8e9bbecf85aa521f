"""Fast DDS shared-memory segments left in /dev/shm by processes that ended without their
DDS teardown (SIGKILL, `os._exit`), and their safe removal.

How Fast DDS marks a segment's owner alive (Fast DDS 2.14, the Jazzy wheels; 3.x names
its files `fastdds_`): a participant's data segment is `<dir>/fastrtps_<16 hex>` and its
lock file `<name>_el`. The owner creates the lock file and takes an exclusive `flock` on
it first (`RobustExclusiveLock`; a name it cannot lock is given up for a fresh random one),
creates the segment only then, and holds the lock until the segment is removed; the
kernel drops a `flock` when its process dies. So a lock file that can be locked is a dead
owner's, and a segment without a lock file has none (Fast DDS's own readers remove the
lock file first when they find an owner gone). This is the test `fastdds shm clean`
makes (tools/fastdds/shm/clean.py) and Fast DDS's own watchdog (`is_locked`).

Removal happens only while this process holds the dead owner's lock, segment first. Races
with a live process are harmless by Fast DDS's protocol: a new owner that finds its fresh
lock file locked by the probe takes another name, and one whose lock file was removed
between its open and its lock sees it gone (its `stat` check) and starts again.

Port files (`fastrtps_port<N>`, their `_el`/`_sl` locks, `sem.fastrtps_port<N>_mutex`) are
left alone: their names are reused by every new participant of a domain, which opens the
existing lock file (a probe holding it at that moment would fail that participant's port),
and Fast DDS repairs a zombie port itself when it opens it; their number is bounded by the
port ids in use (about 50 kB each, segments about 0.5 MB).

Only regular files are segments and lock files: a name of the pattern that is a directory,
a link or a FIFO is skipped (never removed), and a lock file is opened without blocking or
following a link (O_NONBLOCK | O_NOFOLLOW, then fstat), so a FIFO there never hangs the scan.
"""

from __future__ import annotations

import errno
import fcntl
import os
import re
import stat
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["SHM_DIR", "ShmReport", "scan_segments", "clean_segments"]

SHM_DIR = Path("/dev/shm")
_SEGMENT = re.compile(r"^fast(?:rtps|dds)_[0-9a-f]{16}$")
_LOCK = "_el"


@dataclass
class ShmReport:
    """Fast DDS data segments of a directory: in use, and left by ended processes (files,
    bytes). `removed`: whether the stale ones were removed (False: only counted)."""

    directory: str
    in_use: int = 0
    in_use_bytes: int = 0
    stale: int = 0
    stale_bytes: int = 0
    removed: bool = False
    stale_files: list[str] = field(default_factory=list)

    def as_dict(self) -> dict:
        return {"directory": self.directory, "in_use": self.in_use,
                "in_use_bytes": self.in_use_bytes, "stale": self.stale,
                "stale_bytes": self.stale_bytes, "removed": self.removed}

    def text(self) -> str:
        mb = 1e-6
        left = "removed" if self.removed else "left (`millctl shm --clean` removes them)"
        return (f"Fast DDS segments in {self.directory}: {self.in_use} in use "
                f"({self.in_use_bytes * mb:.1f} MB), {self.stale} of ended processes "
                f"({self.stale_bytes * mb:.1f} MB) {left}")


def _size(path: Path) -> int:
    try:
        return path.stat().st_blocks * 512  # what the segment holds of memory (sparse)
    except OSError:
        return 0


def _unlink(path: Path) -> None:
    try:
        path.unlink()
    except FileNotFoundError:
        pass  # a live reader's Fast DDS watchdog removed it first


def _is_regular(path: Path) -> bool:
    try:
        return stat.S_ISREG(os.lstat(path).st_mode)
    except OSError:
        return False


def _segment_names(directory: Path) -> list[str]:
    """The data segments, and the lock files whose segment is gone, by segment name (regular
    files only: a directory or a FIFO of such a name is no segment)."""
    try:
        names = os.listdir(directory)
    except FileNotFoundError:
        return []
    segs = {n for n in names if _SEGMENT.match(n)}
    segs |= {n[:-len(_LOCK)] for n in names if n.endswith(_LOCK) and
             _SEGMENT.match(n[:-len(_LOCK)])}
    return sorted(n for n in segs if _is_regular(directory / n)
                  or (not os.path.lexists(directory / n)
                      and _is_regular(directory / f"{n}{_LOCK}")))


def _take_if_dead(lock: Path) -> int | None:
    """An fd holding the exclusive lock of a dead owner's lock file; None while the owner
    lives (or the file is gone; -1: there is no lock file)."""
    try:  # never creates one, never blocks (a FIFO), never follows a link
        fd = os.open(lock, os.O_RDONLY | os.O_CLOEXEC | os.O_NONBLOCK | os.O_NOFOLLOW)
    except FileNotFoundError:
        return -1
    except OSError:
        return None  # not ours to judge (permissions, a link)
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        return None  # a directory or a FIFO: no Fast DDS lock, never removed
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        os.close(fd)
        if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN):
            raise
        return None  # locked: its owner is alive
    return fd


def _visit(directory: Path, remove: bool) -> ShmReport:
    rep = ShmReport(str(directory))
    for name in _segment_names(directory):
        seg, lock = directory / name, directory / f"{name}{_LOCK}"
        size = _size(seg)
        fd = _take_if_dead(lock)
        if fd is None:
            rep.in_use += 1
            rep.in_use_bytes += size
            continue
        try:
            rep.stale += 1
            rep.stale_bytes += size
            rep.stale_files.append(name)
            if remove:  # segment first, while the dead owner's lock is held
                _unlink(seg)
                _unlink(lock)
        finally:
            if fd >= 0:
                os.close(fd)
    rep.removed = remove
    return rep


def scan_segments(directory: Path = SHM_DIR) -> ShmReport:
    """Count the Fast DDS data segments of `directory`: in use, and of ended processes."""
    return _visit(Path(directory), remove=False)


def clean_segments(directory: Path = SHM_DIR) -> ShmReport:
    """Remove the data segments (and lock files) of ended processes from `directory`;
    live processes' segments are never touched (see the module's docstring)."""
    return _visit(Path(directory), remove=True)
