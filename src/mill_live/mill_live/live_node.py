"""`live` node: the contract topics of a running graph, live in Foxglove.

Subscribes raw (`raw=True`, the CDR bytes as received) to every topic the recorder records
(the per-tick topics with the cross-coupling and simulation ones, the scenario, faults,
e-stop and /diagnostics) and forwards each message to a `LiveServer` with its header stamp
as log time (the scenario at its t0, the unstamped ones at the newest stamp seen, or the
t0 before any), so Foxglove shows what a bag would hold, while the run goes. A topic is
declared to the clients with its first message. The per-tick subscriptions are those of
any input (reliable, volatile, depth 1000); the scenario and faults are taken latched, so a
live node started mid-run still gets them. It is not part of the plan: the plant's
readiness check counts at least the planned subscriptions, so it starts beside any graph
(a run of 2000 ticks in lockstep recorded every tick with it beside), e.g.

    ros2 run mill_live live --ros-args -p port:=8765

then open ws://127.0.0.1:8765 in Foxglove (layout: share/mill_live/layouts/mill_live.json).
"""

from __future__ import annotations

from collections.abc import Callable

from rclpy.node import Node

from mill_common import contract as c
from mill_common.config import ConfigError, parse_yaml
from mill_common.timing import scenario_timing
from mill_common.wire import LayoutMismatch, stamp_of
from mill_live.msgdefs import definition
from mill_live.node_params import LIVE
from mill_live.planned import string_of_cdr
from mill_live.server import LiveServer, LiveServerError, check_address
from mill_ros import messages as rm
from mill_ros import qos
from mill_ros.params import ParameterError, declare
from mill_ros.spin import main_for

__all__ = ["LiveNode", "TOPICS", "main"]

# what the recorder records, cross-coupled and simulated
TOPICS = (*c.tick_topics(True, True), c.SCENARIO, c.FAULT, c.ESTOP, c.DIAGNOSTICS)
_UNSTAMPED = frozenset((c.SCENARIO.name, c.ESTOP.name, c.DIAGNOSTICS.name))


def _profile(topic: c.Topic):
    if topic in (c.SCENARIO, c.FAULT):  # published latched, once
        return qos.LATCHED_QOS
    return qos.INPUT_QOS if topic.per_tick else qos.EVENT_INPUT_QOS


class LiveNode(Node):
    def __init__(self, name: str = "live", **kw) -> None:
        super().__init__(name, **kw)
        v = declare(self, LIVE)
        try:
            check_address(v["host"], v["port"])
        except ValueError as exc:
            raise ParameterError(f"parameter {str(exc).removeprefix('live ')}") from None
        try:
            self.live = LiveServer(v["host"], v["port"], planned_path=v["planned_path"])
        except LiveServerError as exc:
            raise ParameterError(f"parameters host/port: {exc}") from None
        # newest header stamp forwarded [ns]: the unstamped ones' log time (before any, the
        # scenario's t0, or the default t0 until the scenario came)
        self._newest = c.DEFAULT_T0_NS
        self._stamped = False
        self._declared: set[str] = set()
        self._subs = [self.create_subscription(rm.msg_type(t), t.node_name, self._callback(t),
                                               _profile(t), raw=True) for t in TOPICS]
        self.get_logger().info(f"serving {self.live.url} (Foxglove: open connection, "
                               f"Foxglove WebSocket); {len(TOPICS)} topics")

    def _callback(self, topic: c.Topic) -> Callable[[bytes], None]:
        name, msgtype = topic.name, topic.msgtype
        unstamped = name in _UNSTAMPED

        def on_raw(data: bytes) -> None:
            self.on_raw(name, msgtype, data, unstamped)

        return on_raw

    def on_raw(self, topic: str, msgtype: str, data: bytes, unstamped: bool) -> None:
        """Forward one message (declaring its topic with the first)."""
        try:
            if not unstamped:
                t = stamp_of(data)
                if t > self._newest or not self._stamped:
                    self._newest, self._stamped = t, True
            elif topic == c.SCENARIO.name:
                t = self._scenario_t0(data)
                if not self._stamped:
                    self._newest = t
            else:
                t = self._newest
        except (LayoutMismatch, ValueError):  # not a stamped little-endian message
            self.get_logger().warning(f"{topic}: a message without a readable stamp, "
                                      "not forwarded", throttle_duration_sec=5.0)
            return
        if topic not in self._declared:
            self.live.channel(topic, msgtype, definition(msgtype))
            self._declared.add(topic)
        self.live.publish(topic, t, data)

    def _scenario_t0(self, data: bytes) -> int:
        """The t0 of a scenario message [ns] (the newest stamp if it has none readable)."""
        try:
            return scenario_timing(parse_yaml(string_of_cdr(data), "scenario"), "scenario")[1]
        except ConfigError:
            return self._newest

    def on_shutdown(self) -> None:
        self.live.close()


def main() -> int:
    return main_for(LiveNode, "live")
