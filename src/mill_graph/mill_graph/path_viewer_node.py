"""`path_viewer` node: the desired and the actual path as `nav_msgs/Path`, frame `machine`.

- `mill/viewer/desired_path`: the scenario's path (from the scenario the plant publishes on
  `mill/scenario`), once, latched (RELIABLE, TRANSIENT_LOCAL), so a viewer that joins late
  still gets it;
- `mill/viewer/actual_path`: the measured positions (`joint_states`) decimated to `rate_hz`
  (default 20 Hz) of the run's own time, republished whenever it grows (latched too).
In Foxglove, a 3D panel shows both paths (topics toggled in its panel settings); in RViz 2,
set Fixed Frame to `machine` and add two Path displays. Names are relative, so
`-r __ns:=/m1` moves the viewer with its graph.
"""

from __future__ import annotations

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path as PathMsg
from rclpy.node import Node

from mill_common import contract as c
from mill_graph.node_params import PATH_VIEWER
from mill_graph.viewer import MAX_ACTUAL_POSES, Decimator, desired_points
from mill_ros import messages as rm
from mill_ros import qos
from mill_ros.params import declare
from mill_ros.spin import main_for
from mill_sim.scenario import parse_scenario, scenario_name_of_text

DESIRED_PATH = "mill/viewer/desired_path"
ACTUAL_PATH = "mill/viewer/actual_path"


def _pose(t_ns: int, p) -> PoseStamped:
    ps = PoseStamped(header=rm.header(t_ns))
    ps.pose.position.x, ps.pose.position.y, ps.pose.position.z = (float(v) for v in p)
    ps.pose.orientation.w = 1.0
    return ps


class PathViewerNode(Node):
    def __init__(self, name: str = "path_viewer", **kw) -> None:
        super().__init__(name, **kw)
        self.out_hz = declare(self, PATH_VIEWER)["rate_hz"]
        self.pub_desired = self.create_publisher(PathMsg, DESIRED_PATH, qos.NEWEST_LATCHED_QOS)
        self.pub_actual = self.create_publisher(PathMsg, ACTUAL_PATH, qos.NEWEST_LATCHED_QOS)
        self.actual = PathMsg(header=rm.header(0))
        self.decimator: Decimator | None = None
        self.create_subscription(rm.msg_type(c.SCENARIO), c.SCENARIO.node_name,
                                 self.on_scenario, qos.LATCHED_QOS)
        self.create_subscription(rm.msg_type(c.JOINT_STATES), c.JOINT_STATES.node_name,
                                 self.on_measurement, qos.INPUT_QOS)

    def on_scenario(self, msg) -> None:
        if self.decimator is not None:
            return
        try:
            scn = parse_scenario(msg.data, scenario_name_of_text(msg.data, "scenario"))
        except ValueError as exc:  # ConfigError: a scenario this viewer cannot read
            self.get_logger().error(f"cannot show the scenario's path: {exc}")
            return
        self.decimator = Decimator(scn.rate_hz, scn.t0_ns, self.out_hz)
        t0 = scn.t0_ns
        path = PathMsg(header=rm.header(t0), poses=[_pose(t0, q) for q in desired_points(scn)])
        self.pub_desired.publish(path)
        self.get_logger().info(f"desired path of {scn.name}: {len(path.poses)} poses; actual "
                               f"path every {self.decimator.every} ticks")

    def on_measurement(self, msg) -> None:
        t = rm.stamp_of(msg)
        if self.decimator is None or not self.decimator.keep(t):
            return
        poses = self.actual.poses
        poses.append(_pose(t, msg.position))
        if len(poses) > MAX_ACTUAL_POSES:
            del poses[: len(poses) - MAX_ACTUAL_POSES]
        self.actual.header.stamp = poses[-1].header.stamp
        self.pub_actual.publish(self.actual)


def main() -> int:
    return main_for(PathViewerNode, "path_viewer")
