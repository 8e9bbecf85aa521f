"""Locating the data files (models, controllers, scenarios) that packages ship."""

from __future__ import annotations

import os
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

from mill_common.config import ConfigError


def shipped_file(package: str, subdir: str, name: str, what: str, suffix: str = ".yaml") -> Path:
    """Resolve a shipped file by name (with or without its suffix), or a path to a file.

    Looks in the package's source tree (`src/<package>/<subdir>/`) and in its installed
    share directory (`<prefix>/share/<package>/<subdir>/`).
    """
    p = Path(name)
    if p.is_file():
        return p
    if "/" in name:
        raise ConfigError(f"{what} not found: {name}")
    name = name.removesuffix(suffix)
    roots = [
        Path(__file__).resolve().parents[2] / package / subdir,
        Path(sys.prefix) / "share" / package / subdir,
    ]
    for root in roots:
        p = root / f"{name}{suffix}"
        if p.is_file():
            return p
    known = sorted({q.stem for r in roots if r.is_dir() for q in r.glob(f"*{suffix}")})
    raise ConfigError(f"unknown {what} {name!r} (shipped: {', '.join(known) or 'none'})")


def write_text_atomic(path: str | Path, text: str,
                      check: Callable[[Path], object] | None = None) -> Path:
    """Write a text file so that it appears complete or not at all.

    The text goes to a temporary file beside `path`, is fsynced, optionally checked
    (`check(tmp_path)` raising refuses it), then renamed over `path`.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        if check is not None:
            check(Path(tmp))
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path
