"""Joining a tick's inputs that arrive on several topics, keyed by their stamp.

A node computes tick k only when every input stamped t_k has arrived (never from a timer).
Pure Python; the nodes feed it from their subscription callbacks.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

__all__ = ["TickJoin"]


class TickJoin:
    """Collects inputs named `names` per stamp; `add` returns them all once complete."""

    def __init__(self, names: Sequence[str], max_pending: int = 1000) -> None:
        self.names = tuple(names)
        self._n = len(self.names)
        self._pending: dict[int, dict[str, Any]] = {}
        self._max = max_pending
        self.last_done = -1  # stamp of the last completed tick

    def add(self, stamp_ns: int, name: str, value: Any) -> dict[str, Any] | None:
        """Record one input; return {name: value} when tick `stamp_ns` is complete."""
        if stamp_ns <= self.last_done:
            return None  # a stale or repeated sample (e.g. a transient-local replay)
        slot = self._pending.setdefault(stamp_ns, {})
        slot[name] = value
        if len(slot) < self._n:
            if len(self._pending) > self._max:
                del self._pending[min(self._pending)]
            return None
        del self._pending[stamp_ns]
        self.last_done = stamp_ns
        for old in [t for t in self._pending if t < stamp_ns]:
            del self._pending[old]
        return slot
