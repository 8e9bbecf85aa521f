"""Locating the data files (models, controllers, scenarios) that packages ship."""

from __future__ import annotations

import os
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

from mill_common.config import ConfigError


def share_roots(package: str, subdir: str) -> list[Path]:
    """Where a package's shipped files of `subdir` can be, in lookup order.

    First the package's share directory from the ament index
    (`ament_index_python.get_package_share_directory`, as any ROS 2 package finds its
    files: a colcon install, or the venv that scripts/setup.sh lays out), then this
    interpreter's prefix (the venv, when AMENT_PREFIX_PATH is not set), then the source tree
    beside this module (`src/<package>/<subdir>/`, for a checkout not yet set up).
    """
    roots: list[Path] = []
    try:
        from ament_index_python.packages import (
            PackageNotFoundError,
            get_package_share_directory,
        )
    except ImportError:  # the cores stay usable without the ROS wheels
        pass
    else:
        try:
            roots.append(Path(get_package_share_directory(package)) / subdir)
        except (PackageNotFoundError, ValueError, OSError):  # OSError: no AMENT_PREFIX_PATH
            pass
    roots.append(Path(sys.prefix) / "share" / package / subdir)
    roots.append(Path(__file__).resolve().parents[2] / package / subdir)
    return roots


def shipped_file(package: str, subdir: str, name: str, what: str, suffix: str = ".yaml") -> Path:
    """Resolve a shipped file by name (with or without its suffix), or a path to a file.

    Looks in the package's installed share directory (`<prefix>/share/<package>/<subdir>/`,
    found through the ament index) and then in its source tree (`src/<package>/<subdir>/`).
    """
    p = Path(name)
    if p.exists() and not p.is_dir():  # a FIFO or a device too: the reader says what it is
        return p
    if "/" in name:
        raise ConfigError(f"{what} not found: {name}")
    name = name.removesuffix(suffix)
    roots = share_roots(package, subdir)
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
