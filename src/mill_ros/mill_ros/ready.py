"""A node's side of the readiness handshake (`mill_common.readiness`): it reports, latched on
`mill/ready`, the matched counts of its contract publishers and input subscriptions, checked
on a steady clock and published again on every change."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import String

from mill_common import contract as c
from mill_common.readiness import ready_report
from mill_ros import qos

__all__ = ["ReadyOut"]


class Input(Protocol):  # an InputSubscription
    topic: str

    def get_publisher_count(self) -> int: ...


class ReadyOut:
    """Publishes the node's readiness report every time its matched counts change."""

    def __init__(self, node: Node, inputs: Sequence[Input], period_s: float = 0.1) -> None:
        self.node = node
        self.inputs = list(inputs)
        self.pub = node.create_publisher(String, c.READY.node_name, qos.LATCHED_QOS)
        # the contract's topics as this node resolves them (its namespace), but its own report
        self._contract = {node.resolve_topic_name(t.node_name) for t in c.CONTRACT_TOPICS.values()
                          if t is not c.READY}
        self._last = ""
        self.timer = node.create_timer(period_s, self.check,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))

    def report(self) -> str:
        pubs = {p.topic_name: p.get_subscription_count() for p in self.node.publishers
                if p.topic_name in self._contract}
        subs = {self.node.resolve_topic_name(s.topic): s.get_publisher_count()
                for s in self.inputs}
        return ready_report(self.node.get_fully_qualified_name(), pubs, subs)

    def check(self) -> None:
        text = self.report()
        if text != self._last:
            self._last = text
            self.pub.publish(String(data=text))
