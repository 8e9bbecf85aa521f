"""A standard ROS 2 publisher (default QoS: depth 10, RELIABLE, VOLATILE) drives hinf_axis."""

from __future__ import annotations

import signal
import subprocess
import time

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState

from mill_common import contract as c
from mill_graph.rosenv import executable_path, ros_env
from mill_msgs.msg import AxisCommand, Setpoint

HINF = str(executable_path("mill_control", "hinf_axis"))


@pytest.fixture
def probe(ros_context):
    node = rclpy.create_node("default_qos_probe", context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    yield node, executor
    executor.shutdown()
    node.destroy_node()


def _stamp(msg, t_ns: int) -> None:
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
    msg.header.frame_id = c.FRAME_ID


def test_hinf_axis_follows_a_default_qos_publisher(probe, domain_id):
    probe, executor = probe
    node = subprocess.Popen([HINF, "--ros-args", "-p", "axis:=x"], env=ros_env(domain_id),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        got: list[AxisCommand] = []
        js = probe.create_publisher(JointState, "/joint_states", 10)  # rclpy's default QoS
        sp = probe.create_publisher(Setpoint, "/mill/setpoint", 10)
        probe.create_subscription(AxisCommand, "/mill/x/command", got.append, 10)
        end = time.monotonic() + 30
        while (js.get_subscription_count() < 1 or sp.get_subscription_count() < 1
               or probe.count_publishers("/mill/x/command") < 1):
            assert time.monotonic() < end and node.poll() is None, "hinf_axis never matched"
            executor.spin_once(timeout_sec=0.05)
        time.sleep(0.5)  # the node's subscriptions match ours, too
        for k in range(20):
            t = c.stamp_ns(k, 1000.0)
            m = JointState(name=list(c.AXES), position=[0.0, 0.0, 0.0])
            _stamp(m, t)
            r = Setpoint()
            _stamp(r, t)
            r.position.x = 1e-6 * k
            js.publish(m)
            sp.publish(r)
            deadline = time.monotonic() + 5
            while len(got) < k + 1 and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)
        assert [(g.header.stamp.sec * 10**9 + g.header.stamp.nanosec) for g in got] == \
            [c.stamp_ns(k, 1000.0) for k in range(20)]
        assert got[0].effort == 0.0 and got[-1].effort > 0.0  # it acts on r - y
    finally:
        node.send_signal(signal.SIGINT)
        out = node.communicate(timeout=20)[0]
    assert "incompatible" not in out.lower(), out
