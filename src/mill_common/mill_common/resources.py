"""Locating the data files (models, controllers, scenarios) that packages ship."""

from __future__ import annotations

import sys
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
