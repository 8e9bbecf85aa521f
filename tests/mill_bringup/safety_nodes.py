"""Test-only rclpy nodes for the safety tests (composed runs: `graph.run_composed(extra=...)`).

- `BadCommandAxis`: the real `hinf_axis` controller of one axis, except that its command of
  one chosen tick is replaced by a given value (NaN, inf): a controller gone wrong.
- `EstopAt`: an operator pressing the e-stop (std_msgs/Bool True on /mill/estop, latched QoS)
  when the measurement of one tick arrives, and releasing it at a later tick.
"""

from __future__ import annotations

from rclpy.node import Node
from rclpy.parameter import Parameter

from mill_common import contract as c
from mill_control.axis_node import HinfAxisNode
from mill_ros import messages as rm
from mill_ros import qos


def overrides(params: dict) -> list[Parameter]:
    """A NodeSpec's parameters as rclpy parameter overrides."""
    return [Parameter(k, value=v) for k, v in params.items()]


class BadCommandAxis(HinfAxisNode):
    """`hinf_axis` whose command stamped `bad_stamp_ns` is `bad_value` instead of the law's."""

    def __init__(self, name: str, bad_stamp_ns: int, bad_value: float, **kw) -> None:
        self.bad_stamp_ns = bad_stamp_ns
        self.bad_value = bad_value
        super().__init__(name, **kw)

    def publish_command(self, t_ns: int, effort_v: float, saturated: bool) -> None:
        super().publish_command(t_ns, self.bad_value if t_ns == self.bad_stamp_ns else effort_v,
                                saturated)


class EstopAt(Node):
    """Publishes e-stop True when /joint_states stamped `press_ns` arrives, False at
    `release_ns` (0 = never), each once."""

    def __init__(self, press_ns: int, release_ns: int = 0, name: str = "test_estop",
                 **kw) -> None:
        super().__init__(name, **kw)
        self.press_ns, self.release_ns = press_ns, release_ns
        self.sent: list[bool] = []
        self.pub = self.create_publisher(rm.msg_type(c.ESTOP), c.ESTOP.name, qos.LATCHED_QOS)
        self.create_subscription(rm.msg_type(c.JOINT_STATES), c.JOINT_STATES.name,
                                 self.on_measurement, qos.TICK_QOS)

    def on_measurement(self, msg) -> None:
        t = rm.stamp_of(msg)
        for stamp, active in ((self.press_ns, True), (self.release_ns, False)):
            if stamp and t == stamp and active not in self.sent:
                self.pub.publish(rm.msg_type(c.ESTOP)(data=active))
                self.sent.append(active)
