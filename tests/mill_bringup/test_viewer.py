"""The path viewer: desired path latched once, actual path at 20 Hz of run time, frame
`machine` (real nodes, composed run)."""

from __future__ import annotations

from nav_msgs.msg import Path as PathMsg
from rclpy.node import Node

from mill_graph import graph
from mill_graph.path_viewer_node import ACTUAL_PATH, DESIRED_PATH, PathViewerNode
from mill_graph.viewer import Decimator, desired_points
from mill_ros.qos import NEWEST_LATCHED_QOS
from mill_sim.scenario import load_scenario


class Probe(Node):
    def __init__(self) -> None:
        super().__init__("viewer_probe")
        self.desired: list = []
        self.actual: list = []
        self.create_subscription(PathMsg, DESIRED_PATH, self.desired.append, NEWEST_LATCHED_QOS)
        self.create_subscription(PathMsg, ACTUAL_PATH, lambda m: self.actual.append(
            [(p.pose.position.x, p.pose.position.y, p.pose.position.z) for p in m.poses]),
            NEWEST_LATCHED_QOS)


def test_viewer_publishes_the_desired_and_the_decimated_actual_path(tmp_path, scenario_file,
                                                                    domain_id):
    scn = load_scenario(str(scenario_file("view", extra="duration_s: 0.5\n")))
    nodes = graph.plan(scn, tmp_path / "bag")
    probe: list[Probe] = []
    graph.run_composed(nodes, 120, domain_id, extra=[
        lambda: PathViewerNode(), lambda: probe.append(Probe()) or probe[0]])
    (p,) = probe
    assert len(p.desired) == 1
    d = p.desired[0]
    assert d.header.frame_id == "machine" and d.poses[0].header.frame_id == "machine"
    want = desired_points(scn)
    assert len(d.poses) == len(want)
    assert [d.poses[-1].pose.position.x, d.poses[-1].pose.position.y,
            d.poses[-1].pose.position.z] == want[-1].tolist()
    # 500 ticks at 1 kHz, one pose every 50 ticks: k = 0, 50, ..., 450
    from mill_bag.bagio import read_run

    run = read_run(tmp_path / "bag")
    assert len(p.actual[-1]) == 10 and len(p.actual) == 10
    assert p.actual[-1] == [tuple(run.measured[k]) for k in range(0, 500, 50)]


def test_decimator_keeps_one_tick_in_rate_over_out_hz():
    d = Decimator(1000.0, 1_000_000_000, 20.0)
    kept = [k for k in range(200) if d.keep(1_000_000_000 + k * 1_000_000)]
    assert kept == [0, 50, 100, 150] and not d.keep(1_000_000_000 + 500_001)
