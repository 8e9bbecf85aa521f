"""The controller manager's own recorder: the bag written in the loop's process, no DDS hop.

`LoopRecorder` takes each tick's serialized messages (the bytes the manager publishes, by the
fixed layouts of `mill_common.wire`) straight from the loop and writes them through
`recording.BagRecorder` (the recorder node's writer: bulk MCAP chunks, flushed to the OS at
least every 0.5 s, recoverable after SIGKILL with `millctl recover`). It registers the
topics the recorder node records (the per-tick topics, /mill/scenario, /mill/fault,
/mill/estop, /diagnostics), the contract's offered QoS for the ones the manager publishes,
and writes each tick in the offline bag's order, so the bag holds, topic by topic, the
messages the offline bag holds (tested). Not thread-safe: one thread (the loop's) writes.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from mill_bag.recording import BagRecorder
from mill_common import contract as c

__all__ = ["LoopRecorder"]


class LoopRecorder:
    """A bag at `path` (must not exist) for a run with or without the cross-coupling."""

    def __init__(self, path: str | Path, cross_coupled: bool) -> None:
        self.bag = BagRecorder(path)
        published = c.tick_topics(cross_coupled) + [c.SCENARIO, c.FAULT]
        for topic in published:
            self.bag.add_topic(topic.name, topic.msgtype)  # offered: the contract's QoS
        for topic in (c.ESTOP, c.DIAGNOSTICS):  # not published here: no offered profile
            self.bag.add_topic(topic.name, topic.msgtype, offered_qos=[])
        self._write = self.bag.write

    def tick(self, t_ns: int, messages: Sequence[tuple[str, bytes]]) -> None:
        """One tick's messages, (topic, CDR bytes) in the offline bag's order, at `t_ns`."""
        write = self._write
        for name, data in messages:
            write(name, t_ns, data)

    def message(self, topic: str, t_ns: int, data: bytes) -> None:
        """Any other message (the scenario string, a fault, an e-stop input)."""
        self._write(topic, t_ns, data)

    def flush_if_due(self) -> None:
        self.bag.flush_if_due()

    def close(self) -> None:
        self.bag.close()
