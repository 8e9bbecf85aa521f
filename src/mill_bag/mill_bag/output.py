"""Where a run writes, and how: checked paths, an exclusive lock, staging, no partial output.

The rule: a run's output is `bags/<stem>/` under the current directory (`<stem>`: the
scenario's file name without directories or suffix), or an explicit `--out` that must not
exist. Nothing the user gave as input is ever moved, replaced or written, and an existing
directory is replaced only when it is an earlier, fault-free bag of this project.

Outputs and locks never follow a symbolic link, and never open anything but a regular
file: an output path that is a link is refused, lock files are opened with O_NOFOLLOW and
O_NONBLOCK and checked to be regular files (a link, a FIFO or a directory planted as one is
refused with one line, never blocked on or written through), and single files are created
with O_EXCL. Names the file system cannot hold, with the hidden names beside them
(`.<name>.tmp-XXXXXXXX`), are refused before anything is made.

A run holds an exclusive `fcntl.flock` on `.<name>.lock` beside its destination for its
whole life (a second run with the same destination refuses at once), writes into a hidden
staging directory `.<name>.tmp-*` beside it and moves the result into place only when
complete. SIGINT and SIGTERM remove the staging directory (`interrupts_as_keyboard`);
a SIGKILL leaves it, and the next run of that name (or `millctl recover --list`) reports it:
`millctl recover <destination>` restores it (see `recovery`).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import shutil
import signal
import stat
import tempfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from mill_common.console import UserError, shown

__all__ = ["OutputError", "OutputBusy", "OutputExists", "StagedRun", "check_output",
           "check_writable_file", "check_names",
           "default_output", "destination_lock", "interrupts_as_keyboard", "lock_path",
           "staged_output", "staged_runs", "stale_staged_runs", "writable_error",
           "write_new_text"]

_LOCK_SUFFIX = ".lock"
_STAGE_INFIX = ".tmp-"
_WRITE_ERRNOS = (errno.ENOSPC, errno.EROFS, errno.EACCES, errno.EDQUOT, errno.EPERM,
                 errno.ENAMETOOLONG, errno.ELOOP)
# bytes a hidden name beside an output adds to its name: `.NAME.tmp-XXXXXXXX` (staging),
# `.NAME.XXXXXXXX.tmp` (an atomic file write), `.NAME.recover-new` (recovery)
_HIDDEN_NAME_BYTES = 14


class OutputError(UserError):
    """An output path that cannot be used: one line for the user (exit status 2)."""


class OutputExists(OutputError):
    """The explicit output exists already."""


class OutputBusy(OutputError):
    """Another run holds the destination's lock."""


class NotALock(OutputError):
    """A lock file's name taken by something else: a symbolic link, a FIFO, a directory."""


def writable_error(exc: OSError, where: Path) -> OutputError | None:
    """The one-line error for an OSError of writing under `where` (full, read-only, denied),
    None for other errors."""
    if exc.errno not in _WRITE_ERRNOS:
        return None
    return OutputError(f"cannot write {shown(where)}: "
                       f"{exc.strerror or os.strerror(exc.errno)}")


def _name_max(path: Path) -> int:
    """The longest file name (bytes) of the nearest existing directory above `path`."""
    for parent in path.parents:
        with contextlib.suppress(OSError, ValueError):
            return os.pathconf(parent, "PC_NAME_MAX")
    return 255


def check_names(path: Path | str, flag: str = "--out") -> Path:
    """Refuse (one line) a path the file system cannot hold before any `exists()` is asked
    of it: a component longer than the file system's name limit, or a final name too long
    for the hidden names made beside it; return it absolute."""
    path = Path(os.path.abspath(path))
    limit = _name_max(path)
    for part in path.parts[1:-1]:
        if len(os.fsencode(part)) > limit:
            raise OutputError(f"{flag}: a directory name longer than {limit} bytes: "
                              f"{shown(part)}")
    n = len(os.fsencode(path.name))
    if n + _HIDDEN_NAME_BYTES > limit:
        raise OutputError(f"{flag}: the name {shown(path.name)} is {n} bytes long; at most "
                          f"{limit - _HIDDEN_NAME_BYTES} fit here (with the hidden names "
                          "beside it)")
    if len(os.fsencode(str(path))) + _HIDDEN_NAME_BYTES >= os.pathconf("/", "PC_PATH_MAX"):
        raise OutputError(f"{flag}: the path is too long ({len(os.fsencode(str(path)))} "
                          "bytes)")
    return path


def _refuse_link(path: Path, flag: str) -> None:
    if path.is_symlink():
        raise OutputError(f"{flag} {shown(path)} is a symbolic link: refusing to write "
                          "through it (give the real path)")


def _parents_are_directories(path: Path) -> None:
    for parent in reversed(path.parents):
        if parent.exists() and not parent.is_dir():
            raise OutputError(f"{shown(parent)} is not a directory")


def default_output(scenario: str, cwd: Path | None = None) -> Path:
    """`<cwd>/bags/<stem>`: the scenario's file name without directories and suffix."""
    stem = Path(scenario).name
    for suffix in (".yaml", ".yml", ".ngc"):
        if stem.endswith(suffix) and len(stem) > len(suffix):
            stem = stem[: -len(suffix)]
    if stem in ("", ".", ".."):
        raise OutputError(f"cannot name a bag after {scenario!r}: give --out")
    return (cwd or Path.cwd()) / "bags" / stem


def _is_our_bag(d: Path) -> bool:
    return (d / "metadata.yaml").is_file() or (d / "summary.json").is_file()


def _faults_of(d: Path) -> list:
    try:
        return list(json.loads((d / "summary.json").read_text()).get("faults") or [])
    except (OSError, ValueError, AttributeError):
        return []


def check_output(final: Path | str, explicit: bool, inputs: Sequence[Path | str] = ()) -> Path:
    """Validate an output directory before anything runs; return it (absolute).

    Refused, each with one line: an empty path; a name the file system cannot hold (with
    the hidden names beside it); a place that takes no file (read-only, denied); a parent
    that is not a directory (`afile is not a directory`); an explicit path that exists; a
    default path that is not one of this project's bags, holds a faulted run (the evidence
    is never replaced) or holds one of the `inputs` (the scenario file, ...)."""
    if str(final) == "":
        raise OutputError("--out is empty")
    final = check_names(final)
    _parents_are_directories(final)
    if explicit:
        if final.exists() or final.is_symlink():
            raise OutputExists("output directory exists, refusing to overwrite: "
                               f"{shown(final)}")
    elif final.exists() or final.is_symlink():
        if not final.is_dir() or final.is_symlink():
            raise OutputError(f"{shown(final)} exists and is not a bag directory; move it or "
                              "give --out")
        if not _is_our_bag(final):
            raise OutputError(f"{shown(final)} exists and is not a bag of an earlier run; move "
                              "it or give --out")
        faults = _faults_of(final)
        if faults:
            codes = ", ".join(sorted({str(f.get("code", "?")) for f in faults
                                      if isinstance(f, dict)}))
            raise OutputError(f"{shown(final)} holds a run that ended by a fault ({codes}): "
                              "it is kept as evidence; move it or give --out")
    for inp in inputs:
        ip = Path(os.path.abspath(inp))
        if ip == final or final in ip.parents:
            raise OutputError(f"the output {shown(final)} would replace the input "
                              f"{shown(ip)}; give --out")
    _probe_writable(final)
    _check_lock_name(final)
    return final


def _check_lock_name(final: Path) -> None:
    """The lock file's name beside `final` is free or a regular file (checked again, without
    a race, when it is opened)."""
    lock = lock_path(final)
    try:
        mode = os.lstat(lock).st_mode
    except FileNotFoundError:
        return
    if not stat.S_ISREG(mode):
        raise NotALock(f"{shown(lock)} is not a lock file (a symbolic link, a FIFO or a "
                       "directory); remove it")


def check_writable_file(path: Path | str, flag: str = "--out") -> Path:
    """Check before any work that a file can be written at `path`: not empty, a name the
    file system holds, not a directory nor a symbolic link, its parents directories (the
    missing ones are made at write time), and the nearest existing one writable (probed
    with a temporary file, removed at once)."""
    if str(path) == "":
        raise OutputError(f"{flag} is empty")
    path = check_names(path, flag)
    _refuse_link(path, flag)
    if path.is_dir():
        raise OutputError(f"{flag} {shown(path)} is a directory")
    if path.exists() and not path.is_file():
        raise OutputError(f"{flag} {shown(path)} is not a regular file")
    _parents_are_directories(path)
    _probe_writable(path)
    return path


def _probe_writable(path: Path) -> None:
    """The nearest existing directory above `path` takes a file (a temporary one, removed
    at once): a read-only, full or denied place is one OutputError line before any work."""
    probe = path.parent
    while not probe.exists():
        probe = probe.parent
    try:
        with tempfile.TemporaryFile(dir=probe):
            pass
    except OSError as exc:
        raise writable_error(exc, path) or exc from None


def write_new_text(path: Path | str, text: str, flag: str = "--out") -> Path:
    """Create the file `path` (which must not exist: O_EXCL, so never through a symbolic
    link) with `text` (UTF-8), its missing parent directories made; a file that cannot be
    written is one OutputError line, and a partly written one is removed."""
    path = check_writable_file(path, flag)
    _mkdirs(path.parent)
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC,
                     0o644)
    except FileExistsError:
        raise OutputExists(f"{flag} {shown(path)} exists, refusing to overwrite") from None
    except OSError as exc:
        raise writable_error(exc, path) or exc from None
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            path.unlink()
        if isinstance(exc, OSError) and (err := writable_error(exc, path)) is not None:
            raise err from None
        raise
    return path


def lock_path(final: Path) -> Path:
    return final.parent / f".{final.name}{_LOCK_SUFFIX}"


def _mkdirs(d: Path) -> None:
    try:
        d.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise OutputError(f"{shown(d)} is not a directory") from None
    except NotADirectoryError:
        bad = next((p for p in reversed(d.parents) if p.exists() and not p.is_dir()), d)
        raise OutputError(f"{shown(bad)} is not a directory") from None
    except OSError as exc:
        raise writable_error(exc, d) or exc from None


def _open_lock(lock: Path, create: bool) -> int | None:
    """An fd of the regular file `lock`, never through a symbolic link and never blocking
    (O_NOFOLLOW | O_NONBLOCK, then fstat); created if `create`, else None when absent.
    NotALock (one line) if the name is a link, a FIFO, a directory or another non-file."""
    flags = os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC
    flags |= (os.O_WRONLY | os.O_CREAT | os.O_APPEND) if create else os.O_RDONLY
    try:
        fd = os.open(lock, flags, 0o644)
    except FileNotFoundError:
        if create:
            raise
        return None
    except OSError as exc:
        if exc.errno in (errno.ELOOP, errno.ENXIO, errno.EISDIR, errno.ENOTDIR):
            raise NotALock(f"{shown(lock)} is not a lock file (a symbolic link, a FIFO or a "
                           "directory); remove it") from None
        raise writable_error(exc, lock.parent) or exc from None
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise NotALock(f"{shown(lock)} is not a lock file (not a regular file); remove it")
    return fd


def _try_lock(lock: Path) -> int | None:
    """Open and flock `lock` exclusively without waiting (an fd); None if another process
    holds it. Retries when the file was replaced between open and flock (a finishing run
    unlinks it)."""
    while True:
        fd = _open_lock(lock, create=True)
        assert fd is not None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            return None
        try:
            same = os.fstat(fd).st_ino == os.lstat(lock).st_ino
        except FileNotFoundError:
            same = False
        if same:
            return fd
        os.close(fd)


@contextlib.contextmanager
def destination_lock(final: Path) -> Iterator[None]:
    """Hold the exclusive lock of `final` (creating its parent); OutputBusy if another run
    holds it. The lock file is removed on exit."""
    final = Path(final)
    _mkdirs(final.parent)
    lock = lock_path(final)
    fd = _try_lock(lock)
    if fd is None:
        raise OutputBusy(f"another run is writing {shown(final)} (lock {shown(lock.name)} is "
                         "held); wait for it or give another --out")
    try:
        yield
    finally:
        with contextlib.suppress(OSError):
            lock.unlink()
        os.close(fd)


def _lock_is_free(final: Path) -> bool:
    """No run holds the lock of `final` (a lock name that is no regular file is held by
    none: runs refuse such a lock)."""
    try:
        fd = _open_lock(lock_path(final), create=False)
    except NotALock:
        return True
    except OSError:
        return False
    if fd is None:
        return True
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    finally:
        os.close(fd)
    return True


@dataclass(frozen=True)
class StagedRun:
    """A hidden staging directory `.<name>.tmp-*` and the run's destination."""

    stage: Path
    final: Path

    @property
    def bag(self) -> Path:
        """Where the run's bag directory is (or would be) inside the stage."""
        return self.stage / self.final.name

    def describe(self) -> str:
        has_bag = self.bag.is_dir() and any(self.bag.glob("*.mcap"))
        what = "a bag" if has_bag else "no bag"
        return f"{shown(self.stage)} ({what}; `millctl recover {shown(self.final)}` restores " \
            "it)" if has_bag else f"{shown(self.stage)} ({what}: safe to delete)"


def staged_runs(final: Path) -> list[StagedRun]:
    """Every staging directory of destination `final`, oldest first."""
    final = Path(final)
    if not final.parent.is_dir():
        return []
    found = [StagedRun(p, final) for p in final.parent.glob(f".{final.name}{_STAGE_INFIX}*")
             if p.is_dir() and not p.is_symlink()]
    return sorted(found, key=lambda s: s.stage.stat().st_mtime)


def stale_staged_runs(parent: Path) -> list[StagedRun]:
    """Staging directories under `parent` that no running run holds (killed runs)."""
    parent = Path(parent)
    if not parent.is_dir():
        return []
    out = []
    for p in sorted(parent.glob(f".*{_STAGE_INFIX}*")):
        name = p.name[1:].rsplit(_STAGE_INFIX, 1)[0]
        if p.is_dir() and not p.is_symlink() and name and _lock_is_free(parent / name):
            out.append(StagedRun(p, parent / name))
    return out


class _Terminated(KeyboardInterrupt):
    """SIGTERM, raised like SIGINT so that every `finally` cleans up."""


@contextlib.contextmanager
def interrupts_as_keyboard() -> Iterator[None]:
    """Within the block SIGTERM raises KeyboardInterrupt (as SIGINT does): staging
    directories and node processes are cleaned up by the code's `finally` clauses."""
    def on_term(signum, frame):
        raise _Terminated()

    try:
        old = signal.signal(signal.SIGTERM, on_term)
    except ValueError:  # not the main thread: leave the handler alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


class KeepStaged(Exception):
    """Raised inside `staged_output` to keep the staging directory (the recorder died: what
    it wrote is evidence `millctl recover` restores); the message is for the user."""


@contextlib.contextmanager
def staged_output(final: Path, explicit: bool, inputs: Sequence[Path | str] = (),
                  log=None) -> Iterator[Path]:
    """Lock `final`, yield a not-yet-existing directory path to write, and move it to
    `final` when the block completes. On an error or an interrupt nothing is left behind
    (except on KeepStaged); a write error (full or read-only file system) becomes one
    OutputError line."""
    final = check_output(final, explicit, inputs)
    with destination_lock(final), interrupts_as_keyboard():
        final = check_output(final, explicit, inputs)  # again, now that we hold the lock
        stale = staged_runs(final)
        if stale and log is not None:
            for s in stale:
                log(f"note: staging directory of an earlier killed run: {s.describe()}")
        try:
            stage = Path(tempfile.mkdtemp(prefix=f".{final.name}{_STAGE_INFIX}",
                                          dir=final.parent))
        except OSError as exc:
            raise writable_error(exc, final.parent) or exc from None
        keep = False
        try:
            work = stage / final.name
            try:
                yield work
            except KeepStaged:
                keep = True
                raise
            except OSError as exc:
                err = writable_error(exc, final)
                if err is None:
                    raise
                raise err from None
            if not work.is_dir():
                raise RuntimeError(f"run produced no output directory {work}")
            if final.exists():
                final.rename(stage / "previous")
            work.rename(final)
        finally:
            if not keep:
                shutil.rmtree(stage, ignore_errors=True)
