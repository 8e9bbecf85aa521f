"""Run output that appears only when complete: stage in a temp dir, then move into place.

An earlier run's directory of the same name is replaced only after the new one is complete;
an explicit `--out` that exists is refused; a failed run leaves nothing behind.
"""

from __future__ import annotations

import contextlib
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

__all__ = ["OutputExists", "staged_output"]


class OutputExists(FileExistsError):
    """The explicit output directory exists already."""


@contextlib.contextmanager
def staged_output(final: Path, explicit: bool) -> Iterator[Path]:
    """Yield a not-yet-existing directory path to write; move it to `final` on success."""
    final = Path(final)
    if explicit and final.exists():
        raise OutputExists(f"output directory exists, refusing to overwrite: {final}")
    final.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=f".{final.name}.tmp-", dir=final.parent))
    try:
        work = stage / final.name
        yield work
        if not work.is_dir():
            raise RuntimeError(f"run produced no output directory {work}")
        if final.exists():
            old = stage / "previous"
            final.rename(old)
            work.rename(final)
        else:
            work.rename(final)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
