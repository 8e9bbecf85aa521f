"""Publishing the nodes' status on `diagnostics` (relative: /diagnostics in the root
namespace) as `diagnostic_msgs/DiagnosticArray`, once per second of the node's clock (wall
time, or sim time with use_sim_time)."""

from __future__ import annotations

from collections.abc import Callable, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

from mill_common import contract as c
from mill_common.diagnostics import Status

__all__ = ["DiagnosticsOut", "diagnostic_array"]


def diagnostic_array(stamp, statuses: Sequence[Status]) -> DiagnosticArray:
    """The message of `statuses` stamped `stamp` (a builtin_interfaces/Time)."""
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    msg.header.frame_id = c.FRAME_ID
    msg.status = [DiagnosticStatus(level=bytes([s.level]), name=s.name, message=s.message,
                                   hardware_id=s.hardware_id,
                                   values=[KeyValue(key=k, value=v) for k, v in s.values])
                  for s in statuses]
    return msg


class DiagnosticsOut:
    """Calls `report()` every `period_s` of the node's clock and publishes the result."""

    def __init__(self, node: Node, report: Callable[[], Sequence[Status]],
                 period_s: float = 1.0) -> None:
        self.node = node
        self.report = report
        self.pub = node.create_publisher(DiagnosticArray, c.DIAGNOSTICS.node_name, 10)
        self.timer = node.create_timer(period_s, self.publish)

    def publish(self) -> None:
        self.pub.publish(diagnostic_array(self.node.get_clock().now().to_msg(), self.report()))

    def close(self) -> None:
        self.node.destroy_timer(self.timer)
        self.node.destroy_publisher(self.pub)
