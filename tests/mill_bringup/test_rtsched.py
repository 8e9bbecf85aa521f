"""Real-time scheduling (`mill_graph.rtsched`): SCHED_FIFO where permitted, a clean
fallback where not, inherited by the processes a FIFO thread starts, undone afterwards."""

from __future__ import annotations

import os
import subprocess
import sys
import threading

from mill_graph import rtsched

POLICY = [sys.executable, "-c", "import os; print(os.sched_getscheduler(0))"]


def _in_a_thread(fn) -> dict:
    """Run fn(out) in a fresh thread (the test runner's own thread is never changed)."""
    out: dict = {}
    t = threading.Thread(target=fn, args=(out,))
    t.start()
    t.join()
    return out


def test_fifo_is_used_inherited_and_undone_or_refused_cleanly():
    def body(out: dict) -> None:
        with rtsched.priority_of_this_thread(rtsched.DEFAULT_PRIORITY) as used:
            out["used"] = used
            out["inside"] = os.sched_getscheduler(0)
            out["priority"] = os.sched_getparam(0).sched_priority
            out["child"] = int(subprocess.run(POLICY, capture_output=True, text=True,
                                              timeout=60).stdout)
        out["after"] = os.sched_getscheduler(0)

    out = _in_a_thread(body)
    if out["used"] == "SCHED_FIFO 50":
        assert (out["inside"], out["priority"]) == (os.SCHED_FIFO, 50)
        assert out["child"] == os.SCHED_FIFO  # a node process started here runs FIFO too
    else:  # not permitted (no root, no CAP_SYS_NICE): said, and nothing changed
        assert out["used"].startswith("SCHED_OTHER (SCHED_FIFO 50 refused: ")
        assert out["inside"] == out["child"] == os.SCHED_OTHER
    assert out["after"] == os.SCHED_OTHER


def test_priority_zero_changes_nothing():
    def body(out: dict) -> None:
        with rtsched.priority_of_this_thread(0) as used:
            out["used"], out["inside"] = used, os.sched_getscheduler(0)

    assert _in_a_thread(body) == {"used": "SCHED_OTHER", "inside": os.SCHED_OTHER}
