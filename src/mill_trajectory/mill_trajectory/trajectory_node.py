"""`trajectory` node: publishes the S-curve setpoint r_k for each measurement y_k.

The measurement is the heartbeat: on /joint_states stamped t_k it publishes /mill/setpoint
stamped t_k (the sample of tick k), from its `SetpointSource`: after a fault stamped t_k it
holds the setpoint of tick k at rest. Its parameters: `mill_trajectory.node_params`
(`scenario_text`, what `millctl run` passes, or the path parameters for a hand start).
"""

from __future__ import annotations

from typing import Any

from rclpy.node import Node

from mill_common import contract as c
from mill_common.config import ConfigError, parse_yaml
from mill_common.machine import load_machine_model
from mill_common.timing import check_node_timing
from mill_common.wire import stamp_of
from mill_ros import messages as rm
from mill_ros import qos
from mill_ros.inputs import raw_inputs
from mill_ros.params import ParameterError, declare
from mill_ros.spin import main_for
from mill_trajectory.node_params import TRAJECTORY
from mill_trajectory.planning import (
    PathLimits,
    Trajectory,
    plan_from_spec,
    scenario_trajectory,
    spec_from_section,
)
from mill_trajectory.sampler import TrajectoryTable
from mill_trajectory.source import SetpointSource


class TrajectoryNode(Node):
    def __init__(self, name: str = "trajectory", **kw) -> None:
        super().__init__(name, **kw)
        v = declare(self, TRAJECTORY)
        self.rate_hz, self.t0_ns = v["rate_hz"], v["t0_ns"]
        traj = self._trajectory(v)
        self.source = SetpointSource(TrajectoryTable(traj))
        self.period_ns = c.period_ns(self.rate_hz)
        self._out = rm.SetpointOut()
        self.pub = self.create_publisher(rm.msg_type(c.SETPOINT), c.SETPOINT.node_name,
                                         qos.TICK_QOS)
        # raw: only the measurement's stamp is needed (mill_common.wire.stamp_of)
        self._inputs, self.inputs = raw_inputs(self, [(c.JOINT_STATES, self.on_measurement)])
        self.create_subscription(rm.msg_type(c.FAULT), c.FAULT.node_name, self.on_fault,
                                 qos.EVENT_INPUT_QOS)
        self.get_logger().info(f"{self._source(v)}, {self.rate_hz:g} Hz, {traj.n_ticks} ticks, "
                               f"{traj.duration:.3f} s of motion")

    @staticmethod
    def _source(v: dict[str, Any]) -> str:
        """Where the setpoints come from, for the configuration line."""
        if v["scenario_text"]:
            name = c.scenario_name_of_text(v["scenario_text"], "")
            return f"scenario {name}" if name else "the scenario_text parameter"
        default = " (the default path: no scenario_text or path given)" if (
            v["path"] == TRAJECTORY.by_name["path"].default) else ""
        return f"path {v['path']}{default}"

    def _trajectory(self, v: dict[str, Any]) -> Trajectory:
        """The scenario's setpoints (`scenario_text`), or those of the path parameters."""
        if v["scenario_text"]:
            try:
                mismatch = check_node_timing(parse_yaml(v["scenario_text"], "scenario"),
                                             self.rate_hz, self.t0_ns)
                traj = scenario_trajectory(v["scenario_text"], self.rate_hz)
            except (ConfigError, ValueError) as exc:
                raise ParameterError(f"parameter scenario_text: {exc}") from None
            if mismatch:
                raise ParameterError(mismatch)
            return traj
        model = load_machine_model(v["model"])
        limits = PathLimits(v["feed_m_s"], v["acceleration_m_s2"], v["jerk_m_s3"],
                            v["rapid_m_s"] or v["feed_m_s"])
        try:
            return plan_from_spec(spec_from_section(parse_yaml(v["path"], "path")), limits,
                                  self.rate_hz, v["settle_ticks"],
                                  [model.axes[a].travel_min_m for a in c.AXES],
                                  [model.axes[a].travel_max_m for a in c.AXES])
        except (ConfigError, ValueError) as exc:
            raise ParameterError(f"parameter path: {exc}") from None

    def on_measurement(self, data: bytes) -> None:
        t = stamp_of(data)
        self.pub.publish(self._out(t, *self.source.setpoint((t - self.t0_ns) // self.period_ns)))

    def on_fault(self, msg) -> None:
        if self.source.stop((rm.stamp_of(msg) - self.t0_ns) // self.period_ns):
            self.get_logger().error(f"fault {msg.code} on '{msg.axis}': {msg.detail}; "
                                    f"trajectory stopped at tick {self.source.held_from}")


def main() -> int:
    return main_for(TrajectoryNode, "trajectory")
