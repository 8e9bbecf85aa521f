"""Inputs of a node: subscriptions that follow their publishers' durability, and a node
started alone saying what it waits for (the input topics with no publisher yet).

Logged once at start (through the node's rclpy logger, so /rosout has it), then repeated at
most every `every_s` seconds while something is still missing, and once more when every
input has a publisher. Checked on a steady (wall) clock: a node with use_sim_time waits for
/clock too, and must still say so.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription
from rclpy.timer import Timer

from mill_common.contract import Topic
from mill_ros.messages import msg_type

__all__ = ["InputWatch", "InputSubscription", "raw_inputs"]


class InputWatch:
    """Watches `topics` (as the node names them) until each has a publisher."""

    def __init__(self, node: Node, topics: Sequence[str], every_s: float = 10.0,
                 period_s: float = 0.5) -> None:
        self.node = node
        self.topics = list(topics)
        self.every_s = every_s
        self.reports = 0  # waiting messages logged
        self.ready: Any = None  # the node's ReadyOut, when raw_inputs made it
        self._last = -float("inf")
        self._timer = node.create_timer(period_s, self.check,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))

    def missing(self) -> list[str]:
        return [t for t in self.topics if self.node.count_publishers(t) == 0]

    def check(self) -> None:
        missing = self.missing()
        log = self.node.get_logger()
        if not missing:
            if self.reports:
                log.info("every input has a publisher now")
            self._timer.cancel()  # not destroyed inside its own callback (EventsExecutor)
            return
        now = time.monotonic()
        if now - self._last >= self.every_s:
            self._last = now
            self.reports += 1
            names = ", ".join(self.node.resolve_topic_name(t) for t in missing)
            log.info(f"waiting for inputs: no publisher yet on {names}")


class InputSubscription:
    """A subscription to an input topic whose durability follows its publishers.

    It is made once a publisher of `topic` is discovered: TRANSIENT_LOCAL when every
    publisher then known offers it (the graph's own publishers: a sample published before
    this matched is still delivered), else VOLATILE (a default-QoS publisher, `ros2 topic
    pub`). RELIABLE, KEEP_LAST(`depth`) either way. Until then `sub` is None; the plant's
    wait for the graph counts subscriptions, so it waits for this one too.
    """

    def __init__(self, node: Node, msgtype: type, topic: str, callback, depth: int = 1000,
                 poll_s: float = 0.02, raw: bool = False) -> None:
        self.node, self.msgtype, self.topic, self.callback = node, msgtype, topic, callback
        self.depth, self.raw = depth, raw
        self.sub: Subscription | None = None
        self.durability: DurabilityPolicy | None = None
        self._timer: Timer | None = node.create_timer(
            poll_s, self._try, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._try()

    def _try(self) -> None:
        if self.sub is not None:
            return
        infos = self.node.get_publishers_info_by_topic(self.topic)
        if not infos:
            return
        latched = all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                      for i in infos)
        self.durability = (DurabilityPolicy.TRANSIENT_LOCAL if latched
                           else DurabilityPolicy.VOLATILE)
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=self.depth,
                         reliability=ReliabilityPolicy.RELIABLE, durability=self.durability)
        self.sub = self.node.create_subscription(self.msgtype, self.topic, self.callback, qos,
                                                 raw=self.raw)
        self._cancel()

    def _cancel(self) -> None:
        if self._timer is not None:
            self._timer.cancel()  # destroyed in destroy(), not inside its own callback

    def _destroy_timer(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self.node.destroy_timer(self._timer)
            self._timer = None

    def get_publisher_count(self) -> int:
        return self.sub.get_publisher_count() if self.sub is not None else 0

    def destroy(self) -> None:
        self._destroy_timer()
        if self.sub is not None:
            self.node.destroy_subscription(self.sub)
            self.sub = None


def raw_inputs(node: Node, inputs: Sequence[tuple[Topic, Callable[[bytes], None]]]
               ) -> tuple[list[InputSubscription], InputWatch]:
    """A node's raw inputs: an InputSubscription per contract topic handing its callback
    the serialized CDR bytes (decoded by the fixed layouts of `mill_common.wire`), and the
    InputWatch that says which of them has no publisher yet; the watch's `ready` reports
    the node's matched endpoints for the plant's start (`mill_ros.ready`)."""
    from mill_ros.ready import ReadyOut

    subs = [InputSubscription(node, msg_type(topic), topic.node_name, callback, raw=True)
            for topic, callback in inputs]
    watch = InputWatch(node, [topic.node_name for topic, _ in inputs])
    watch.ready = ReadyOut(node, subs)
    return subs, watch
