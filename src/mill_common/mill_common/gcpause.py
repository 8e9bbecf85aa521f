"""The cyclic garbage collector paused over a stretch of code that makes many small objects
and no reference cycles (tick loops, tuple tables).

A run that keeps every tick holds millions of tuples; each full collection walks them all,
and CPython triggers one whenever the long-lived objects have grown by a quarter: a quarter
million kept ticks spend about 40 % of the loop's time in the collector (measured on a full
chapter 4 cut, 7.2 -> 4.1 s CPU). Reference counting still frees everything acyclic at once.
"""

from __future__ import annotations

import gc
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["gc_paused"]


@contextmanager
def gc_paused() -> Iterator[None]:
    """Disable the cyclic collector inside the block; restore its previous state after."""
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()
