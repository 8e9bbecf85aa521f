"""A run's size before anything is allocated: its tick count, its bag's bytes, the free disk.

`check_ticks` refuses a run above the tick ceiling (`DEFAULT_MAX_TICKS`, `--max-ticks`);
`check_memory` one that needs more memory than the process may take (`run_memory_bytes`;
`mill_common.memory`: the machine's and `ulimit -v`'s);
`bag_bytes` is the size of the run's MCAP file, from the exact CDR size of one tick's messages
plus the MCAP record and index overhead; `check_disk` refuses a run whose bag would not fit
in the free space of the output's file system (`shutil.disk_usage`). Each refusal is one
line naming the limit.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from mill_common import contract as c
from mill_common.memory import BudgetError, check_memory, human_bytes
from mill_common.timing import MAX_RATE_HZ

__all__ = ["DEFAULT_MAX_TICKS", "MAX_RATE_HZ", "BudgetError", "bag_bytes", "check_disk",
           "check_memory", "check_ticks", "run_memory_bytes"]

DEFAULT_MAX_TICKS = 20_000_000
_MCAP_PER_MESSAGE = 31 + 16  # Message record header + its MessageIndex entry (bytes)
_FIXED_BYTES = 2 * 1024 * 1024  # schemas, chunk and summary records, metadata, summary, plots


def check_ticks(n_ticks: float, max_ticks: int, what: str) -> None:
    """Refuse 0 ticks and more than `max_ticks`; `what` says where the count comes from."""
    if n_ticks < 1:
        raise BudgetError(f"{what} gives {n_ticks:.0f} ticks: a run needs at least 1")
    if n_ticks > max_ticks:
        raise BudgetError(f"{what} gives {n_ticks:.3g} ticks, above the limit of "
                          f"{max_ticks:.3g} ticks (--max-ticks raises it)")


def _tick_message_bytes(cross_coupled: bool) -> int:
    # the per-tick messages' fixed CDR sizes (mill_common.wire: rosbags' bytes)
    from mill_common.wire import layouts

    return sum(layouts()[t.name].size + _MCAP_PER_MESSAGE for t in c.tick_topics(cross_coupled))


def bag_bytes(n_ticks: int, cross_coupled: bool, scenario_bytes: int = 0) -> int:
    """Bytes of a run's output (MCAP file, metadata, summary, plots), an upper estimate."""
    return n_ticks * _tick_message_bytes(cross_coupled) + scenario_bytes + _FIXED_BYTES


def check_disk(final: Path, need_bytes: int) -> None:
    """Refuse a run whose output would not fit in the free space where `final` goes."""
    probe = Path(final).absolute()
    while not probe.exists():
        probe = probe.parent
    free = shutil.disk_usage(probe).free
    if need_bytes > free:
        raise BudgetError(f"{final}: the run needs about {human_bytes(need_bytes)}, "
                          f"{human_bytes(free)} free (No space left on device)")


# resident bytes per tick a run needs beyond the interpreter's (measured: offline runs hold
# one 20k-tick chunk (about 60 MB) and the sampled motion, 13 floats a tick; reading a graph
# run's bag back for its figures holds about 40 floats a tick)
_BASE_BYTES = 400 * 1024 * 1024
_MOTION_BYTES_PER_TICK = 13 * 8
_READ_BYTES_PER_TICK = 40 * 8


def run_memory_bytes(n_ticks: int, motion_ticks: int, mode: str) -> int:
    """Resident memory a run needs, an upper estimate (bytes)."""
    need = _BASE_BYTES + motion_ticks * _MOTION_BYTES_PER_TICK
    if mode != "offline":
        need += n_ticks * _READ_BYTES_PER_TICK
    return need
