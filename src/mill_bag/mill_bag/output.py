"""Where a run writes, and how: checked paths, an exclusive lock, staging, no partial output.

The rule: a run's output is `bags/<stem>/` under the current directory (`<stem>`: the
scenario's file name without directories or suffix), or an explicit `--out` that must not
exist. Nothing the user gave as input is ever moved, replaced or written, and an existing
directory is replaced only when it is an earlier, fault-free bag of this project.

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
import tempfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from mill_common.console import UserError

__all__ = ["OutputError", "OutputBusy", "OutputExists", "StagedRun", "check_output",
           "check_writable_file",
           "default_output", "destination_lock", "interrupts_as_keyboard", "lock_path",
           "staged_output", "staged_runs", "stale_staged_runs", "writable_error"]

_LOCK_SUFFIX = ".lock"
_STAGE_INFIX = ".tmp-"
_WRITE_ERRNOS = (errno.ENOSPC, errno.EROFS, errno.EACCES, errno.EDQUOT, errno.EPERM)


class OutputError(UserError):
    """An output path that cannot be used: one line for the user (exit status 2)."""


class OutputExists(OutputError):
    """The explicit output exists already."""


class OutputBusy(OutputError):
    """Another run holds the destination's lock."""


def writable_error(exc: OSError, where: Path) -> OutputError | None:
    """The one-line error for an OSError of writing under `where` (full, read-only, denied),
    None for other errors."""
    if exc.errno not in _WRITE_ERRNOS:
        return None
    return OutputError(f"cannot write {where}: {exc.strerror or os.strerror(exc.errno)}")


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

    Refused, each with one line: an empty path; a parent that is not a directory (`afile is
    not a directory`); an explicit path that exists; a default path that is not one of this
    project's bags, holds a faulted run (the evidence is never replaced) or holds one of the
    `inputs` (the scenario file, ...)."""
    if str(final) == "":
        raise OutputError("--out is empty")
    final = Path(os.path.abspath(final))
    for parent in reversed(final.parents):
        if parent.exists() and not parent.is_dir():
            raise OutputError(f"{parent} is not a directory")
    if explicit:
        if final.exists() or final.is_symlink():
            raise OutputExists(f"output directory exists, refusing to overwrite: {final}")
    elif final.exists() or final.is_symlink():
        if not final.is_dir() or final.is_symlink():
            raise OutputError(f"{final} exists and is not a bag directory; move it or give --out")
        if not _is_our_bag(final):
            raise OutputError(f"{final} exists and is not a bag of an earlier run; move it or "
                              "give --out")
        faults = _faults_of(final)
        if faults:
            codes = ", ".join(sorted({str(f.get("code", "?")) for f in faults
                                      if isinstance(f, dict)}))
            raise OutputError(f"{final} holds a run that ended by a fault ({codes}): it is "
                              "kept as evidence; move it or give --out")
    for inp in inputs:
        ip = Path(os.path.abspath(inp))
        if ip == final or final in ip.parents:
            raise OutputError(f"the output {final} would replace the input {ip}; give --out")
    return final


def check_writable_file(path: Path | str, flag: str = "--out") -> Path:
    """Check before any work that a file can be written at `path`: not empty, its parents
    directories (the missing ones are made at write time), and the nearest existing one
    writable (probed with a temporary file, removed at once)."""
    if str(path) == "":
        raise OutputError(f"{flag} is empty")
    path = Path(os.path.abspath(path))
    if path.is_dir():
        raise OutputError(f"{flag} {path} is a directory")
    probe = path.parent
    for parent in reversed(path.parents):
        if parent.exists() and not parent.is_dir():
            raise OutputError(f"{parent} is not a directory")
    while not probe.exists():
        probe = probe.parent
    try:
        with tempfile.TemporaryFile(dir=probe):
            pass
    except OSError as exc:
        raise writable_error(exc, path) or exc from None
    return path


def lock_path(final: Path) -> Path:
    return final.parent / f".{final.name}{_LOCK_SUFFIX}"


def _mkdirs(d: Path) -> None:
    try:
        d.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise OutputError(f"{d} is not a directory") from None
    except NotADirectoryError:
        bad = next((p for p in reversed(d.parents) if p.exists() and not p.is_dir()), d)
        raise OutputError(f"{bad} is not a directory") from None
    except OSError as exc:
        raise writable_error(exc, d) or exc from None


def _try_lock(lock: Path) -> IO[bytes] | None:
    """Open and flock `lock` exclusively without waiting; None if another process holds it.
    Retries when the file was replaced between open and flock (a finishing run unlinks it)."""
    while True:
        try:
            fh = open(lock, "ab")
        except OSError as exc:
            raise writable_error(exc, lock.parent) or exc from None
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.close()
            return None
        try:
            same = os.fstat(fh.fileno()).st_ino == os.stat(lock).st_ino
        except FileNotFoundError:
            same = False
        if same:
            return fh
        fh.close()


@contextlib.contextmanager
def destination_lock(final: Path) -> Iterator[None]:
    """Hold the exclusive lock of `final` (creating its parent); OutputBusy if another run
    holds it. The lock file is removed on exit."""
    final = Path(final)
    _mkdirs(final.parent)
    lock = lock_path(final)
    fh = _try_lock(lock)
    if fh is None:
        raise OutputBusy(f"another run is writing {final} (lock {lock.name} is held); "
                         "wait for it or give another --out")
    try:
        yield
    finally:
        with contextlib.suppress(OSError):
            lock.unlink()
        fh.close()


def _lock_is_free(final: Path) -> bool:
    lock = lock_path(final)
    if not lock.exists():
        return True
    try:
        fh = open(lock, "ab")
    except OSError:
        return False
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    finally:
        fh.close()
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
        return f"{self.stage} ({what}; `millctl recover {self.final}` restores it)" \
            if has_bag else f"{self.stage} ({what}: safe to delete)"


def staged_runs(final: Path) -> list[StagedRun]:
    """Every staging directory of destination `final`, oldest first."""
    final = Path(final)
    if not final.parent.is_dir():
        return []
    found = [StagedRun(p, final) for p in final.parent.glob(f".{final.name}{_STAGE_INFIX}*")
             if p.is_dir()]
    return sorted(found, key=lambda s: s.stage.stat().st_mtime)


def stale_staged_runs(parent: Path) -> list[StagedRun]:
    """Staging directories under `parent` that no running run holds (killed runs)."""
    parent = Path(parent)
    if not parent.is_dir():
        return []
    out = []
    for p in sorted(parent.glob(f".*{_STAGE_INFIX}*")):
        name = p.name[1:].rsplit(_STAGE_INFIX, 1)[0]
        if p.is_dir() and name and _lock_is_free(parent / name):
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
