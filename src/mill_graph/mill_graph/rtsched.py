"""Real-time scheduling of a loop: SCHED_FIFO when the OS permits it, a clean fallback.

A 1 kHz loop beside busy processes loses slots to the scheduler (a normal-priority thread
waits behind them) and to the garbage collector (a full collection walks every object).
`fifo(priority)` puts the calling thread on SCHED_FIFO (root or CAP_SYS_NICE; refused
otherwise, and then the thread keeps its normal priority) and freezes the objects made so
far out of the collector's reach (`gc.freeze`); it says what it used, for the run's figures.
Threads started afterwards by a FIFO thread inherit its policy (DDS's threads, when
`priority_of_this_thread` wraps the start of a ROS context). Linux only; elsewhere the
fallback applies. The kernel's RT throttling (95 % of each second by default) keeps a
runaway FIFO loop from starving the machine.
"""

from __future__ import annotations

import contextlib
import gc
import os
import threading
from collections.abc import Iterator

__all__ = ["DEFAULT_PRIORITY", "fifo", "fifo_thread", "priority_of_this_thread"]

DEFAULT_PRIORITY = 50  # what `--realtime` asks for (as ros2_control's thread_priority)


def fifo(priority: int) -> str:
    """SCHED_FIFO at `priority` (1-99; 0: leave the thread alone) for the calling thread,
    and `gc.freeze()`; returns e.g. "SCHED_FIFO 50", or "SCHED_OTHER (SCHED_FIFO 50
    refused: Operation not permitted)"."""
    gc.collect()
    gc.freeze()  # a full collection no longer walks the objects made so far
    if not priority:
        return "SCHED_OTHER"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError) as exc:  # not permitted, or not Linux
        why = getattr(exc, "strerror", None) or str(exc)
        return f"SCHED_OTHER (SCHED_FIFO {priority} refused: {why})"
    return f"SCHED_FIFO {priority}"


def fifo_thread(thread: threading.Thread, priority: int) -> bool:
    """SCHED_FIFO at `priority` for another (running) thread of this process, e.g. one a
    real-time loop waits on; False where the OS refuses or the thread has ended."""
    tid = thread.native_id
    if not priority or tid is None or not thread.is_alive():
        return False
    try:
        os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError):
        return False
    return True


@contextlib.contextmanager
def priority_of_this_thread(priority: int) -> Iterator[str]:
    """`fifo(priority)` for the calling thread while the block runs (the threads it starts
    keep the policy), then its normal priority again; yields what `fifo` returned."""
    if not priority:
        yield "SCHED_OTHER"
        return
    used = fifo(priority)
    try:
        yield used
    finally:
        if used.startswith("SCHED_FIFO"):
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        gc.unfreeze()
