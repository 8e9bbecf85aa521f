"""Small real file systems for tests: a tmpfs of a given size, optionally read-only.

The tests run as root, for whom chmod does not stop writes; a mount does. Each mount is made
and removed by the fixture; a test is skipped only if the kernel refuses the mount.
"""

from __future__ import annotations

import contextlib
import subprocess
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest


@contextlib.contextmanager
def tmpfs(where: Path, size: str = "64k", read_only: bool = False,
          fill: bool = False, content: Callable[[Path], object] | None = None
          ) -> Iterator[Path]:
    """Mount a tmpfs of `size` at `where` (created); `content(where)` puts files in it;
    `fill`: write until it is full; `read_only`: remount it read-only. Unmounted on exit."""
    where.mkdir(parents=True, exist_ok=True)
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
    try:
        if content is not None:
            content(where)
        if fill:
            with contextlib.suppress(OSError), open(where / "filler", "wb") as fh:
                while True:
                    fh.write(b"\0" * 4096)
                    fh.flush()
        if read_only:
            subprocess.run(["mount", "-o", "remount,ro", str(where)], check=True)
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], check=False)
