"""The project's cache directory and a disk cache of matrix exponentials.

A cached offline run (`millctl run ... --mode offline`, gate verdict stored) would import
scipy only for the exact ZOH discretisation of the plants (`scipy.linalg.expm`); importing
scipy.linalg alone costs 0.1-0.3 s here, a fifth of the whole command. `expm` stores each
result under the hash of its input's bytes and the scipy version, and reads it back as the
same float64 bits (`.npy`), so a cached result equals a computed one exactly.

Location (shared with the gate cache and the message definitions): `$MILL_CACHE_DIR`, else
`$XDG_CACHE_HOME/mill-motion`, else `~/.cache/mill-motion`; files `expm/<sha256>.npy`,
written atomically. An unwritable, unreadable or damaged entry only means the exponential
is computed.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import os
import tempfile
from functools import cache
from pathlib import Path

import numpy as np

__all__ = ["cache_dir", "expm", "expm_path"]


def cache_dir() -> Path:
    """The project's cache directory (not created here)."""
    if os.environ.get("MILL_CACHE_DIR"):
        return Path(os.environ["MILL_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "mill-motion"


@cache
def _scipy_version() -> str:
    """scipy's version from its metadata (looked up once: a run discretises six blocks)."""
    try:
        return importlib.metadata.version("scipy")
    except importlib.metadata.PackageNotFoundError:
        return "-"


def expm_path(m: np.ndarray) -> Path:
    """Where the exponential of the square float64 matrix m is stored."""
    m = np.ascontiguousarray(m, dtype=np.float64)
    h = hashlib.sha256(f"expm {m.shape} scipy {_scipy_version()}\0".encode())
    h.update(m.tobytes())
    return cache_dir() / "expm" / f"{h.hexdigest()}.npy"


def expm(m: np.ndarray) -> np.ndarray:
    """scipy.linalg.expm(m), read from the cache when it was computed before."""
    m = np.ascontiguousarray(m, dtype=np.float64)
    path = expm_path(m)
    try:
        got = np.load(path, allow_pickle=False)
        if got.shape == m.shape and got.dtype == np.float64:
            return got
    except (OSError, ValueError, EOFError):
        pass
    import scipy.linalg  # here only: a cached run imports no scipy

    ex = np.asarray(scipy.linalg.expm(m), dtype=np.float64)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=".npy")
        try:
            with os.fdopen(fd, "wb") as f:
                np.save(f, ex, allow_pickle=False)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    except OSError:
        pass
    return ex
