"""How much memory this process may still take, and the refusal of work that needs more.

`available_memory` is the smaller of what the machine has (MemAvailable) and what the
process's limits leave it (`ulimit -v`: RLIMIT_AS less the address space already mapped;
`ulimit -d`: RLIMIT_DATA less the data segment), so a run under `ulimit -v 4000000` is
refused with one line instead of ending in MemoryError halfway. `check_memory` is that
refusal (`BudgetError`, a ConfigError: exit status 2 at the CLI, `<node>: error:` in a node).
"""

from __future__ import annotations

import resource

from mill_common.config import ConfigError

__all__ = ["BudgetError", "available_memory", "check_memory", "human_bytes"]


class BudgetError(ConfigError):
    """Work larger than a limit (ticks, memory, disk): one line for the user."""


def human_bytes(n: float) -> str:
    """`n` bytes for a message: `512 B`, `4.1 GB`, `3015.9 TB`, `3.02e+288 TB`."""
    for unit in ("B", "kB", "MB", "GB"):
        if n < 1000:
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000
    return f"{n:.1f} TB" if n < 1e6 else f"{n:.3g} TB"


def _proc_kib(path: str, field: str) -> int | None:
    """A `field: N kB` line of a /proc file, in bytes."""
    try:
        with open(path, encoding="ascii") as fh:
            for line in fh:
                if line.startswith(field + ":"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def available_memory() -> int | None:
    """Bytes this process may still allocate (see the module docstring); None if unknown."""
    free = _proc_kib("/proc/meminfo", "MemAvailable")
    for limit, field in ((resource.RLIMIT_AS, "VmSize"), (resource.RLIMIT_DATA, "VmData")):
        soft = resource.getrlimit(limit)[0]
        if soft == resource.RLIM_INFINITY:
            continue
        used = _proc_kib("/proc/self/status", field) or 0
        room = max(soft - used, 0)
        free = room if free is None else min(free, room)
    return free


def check_memory(need_bytes: float, what: str) -> None:
    """Refuse work that needs more memory than this process may still take."""
    free = available_memory()
    if free is not None and need_bytes > free:
        raise BudgetError(f"{what} needs about {human_bytes(need_bytes)} of memory, "
                          f"{human_bytes(free)} available")
