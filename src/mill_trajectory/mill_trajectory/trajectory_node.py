"""`trajectory` node: publishes the S-curve setpoint r_k for each measurement y_k.

The measurement is the heartbeat: on /joint_states stamped t_k it publishes /mill/setpoint
stamped t_k (the sample of tick k), from its `SetpointSource`: after a fault stamped t_k it
holds the setpoint of tick k at rest.
"""

from __future__ import annotations

from rclpy.node import Node

from mill_common import contract as c
from mill_common.config import ConfigError, parse_yaml
from mill_common.machine import load_machine_model
from mill_common.wire import stamp_of
from mill_ros import messages as rm
from mill_ros import qos
from mill_ros.inputs import InputSubscription, InputWatch
from mill_ros.params import ParameterError, Params
from mill_ros.spin import main_for
from mill_trajectory.planning import PathLimits, plan_from_spec, spec_from_section
from mill_trajectory.sampler import TrajectoryTable
from mill_trajectory.source import SetpointSource

DEFAULT_PATH = ("{type: inclined_circle, diameter_mm: 5, inclination_deg: 45, axis: x, "
                "start_mm: [0, 0, 0]}")


class TrajectoryNode(Node):
    def __init__(self, name: str = "trajectory", **kw) -> None:
        super().__init__(name, **kw)
        p = Params(self)
        self.rate_hz = p.number("rate_hz", 1000.0, "control rate (Hz)", positive=True)
        self.t0_ns = p.integer("t0_ns", c.DEFAULT_T0_NS, "stamp of tick 0 (ns)", lo=1)
        path_text = p.string("path", DEFAULT_PATH, "path as YAML (scenario `path:` syntax)")
        feed = p.number("feed_m_s", 1.6e-3, "velocity limit along the path (m/s)", positive=True)
        acc = p.number("acceleration_m_s2", 5e-3, "acceleration limit (m/s^2)", positive=True)
        jerk = p.number("jerk_m_s3", 5e-2, "jerk limit (m/s^3)", positive=True)
        rapid = p.number("rapid_m_s", 0.0, "G0 speed of part programs (m/s); 0 = the feed",
                         lo=0.0)
        limits = PathLimits(feed, acc, jerk, rapid or feed)
        settle = p.integer("settle_ticks", 0, "ticks at rest appended to the motion")
        model = load_machine_model(p.string("model", "machine_default", "machine model file"))
        try:
            traj = plan_from_spec(spec_from_section(parse_yaml(path_text, "path")), limits,
                                  self.rate_hz, settle,
                                  [model.axes[a].travel_min_m for a in c.AXES],
                                  [model.axes[a].travel_max_m for a in c.AXES])
        except (ConfigError, ValueError) as exc:
            raise ParameterError(f"parameter path: {exc}") from None
        self.source = SetpointSource(TrajectoryTable(traj))
        self.period_ns = c.period_ns(self.rate_hz)
        self._out = rm.SetpointOut()
        self.pub = self.create_publisher(rm.msg_type(c.SETPOINT), c.SETPOINT.node_name,
                                         qos.TICK_QOS)
        # raw: only the measurement's stamp is needed (mill_common.wire.stamp_of)
        self._inputs: list[InputSubscription] = []
        self._inputs.append(InputSubscription(
            self, rm.msg_type(c.JOINT_STATES), c.JOINT_STATES.node_name, self.on_measurement,
            raw=True))
        self.create_subscription(rm.msg_type(c.FAULT), c.FAULT.node_name, self.on_fault,
                                 qos.EVENT_INPUT_QOS)
        self.inputs = InputWatch(self, [c.JOINT_STATES.node_name])
        self.get_logger().info(f"{traj.n_ticks} ticks, {traj.duration:.3f} s of motion")

    def on_measurement(self, data: bytes) -> None:
        t = stamp_of(data)
        self.pub.publish(self._out(t, *self.source.setpoint((t - self.t0_ns) // self.period_ns)))

    def on_fault(self, msg) -> None:
        if self.source.stop((rm.stamp_of(msg) - self.t0_ns) // self.period_ns):
            self.get_logger().error(f"fault {msg.code} on '{msg.axis}': {msg.detail}; "
                                    f"trajectory stopped at tick {self.source.held_from}")


def main() -> int:
    return main_for(TrajectoryNode, "trajectory")
