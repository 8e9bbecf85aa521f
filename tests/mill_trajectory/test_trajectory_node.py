"""The trajectory node's hold after a fault (real rclpy, real DDS), and SetpointSource."""

from __future__ import annotations

import time

from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from mill_common import contract as c
from mill_ros import messages as rm
from mill_ros import qos
from mill_trajectory.source import SetpointSource


class Table:
    """Setpoint k: position (k, 2k, 3k) mm moving at 1 mm/s along x."""

    def setpoint(self, k):
        return ((k * 1e-3, 2 * k * 1e-3, 3 * k * 1e-3), (1e-3, 0.0, 0.0), (0.0, 0.0, 0.0),
                (1.0, 0.0, 0.0))


def test_source_holds_the_fault_tick_at_rest():
    s = SetpointSource(Table())
    for k in range(4):
        s.setpoint(k)
    assert s.stop(3) and not s.stop(5)  # the first fault stops; later ones change nothing
    held = (Table().setpoint(3)[0], (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0))
    assert s.setpoint(4) == s.setpoint(9) == held
    assert s.setpoint(3) == Table().setpoint(3)  # a tick up to the fault's own is unchanged


def test_source_holds_the_newest_answered_tick_for_a_late_fault():
    s = SetpointSource(Table())
    for k in range(6):
        s.setpoint(k)
    s.stop(2)  # a fault of tick 2 learnt after tick 5 was answered
    assert s.held_from == 5 and s.setpoint(6)[0] == Table().setpoint(5)[0]


def test_trajectory_node_holds_at_rest_after_a_fault(ros_context):
    """Measurements of ticks 0..9 with a TRAVEL_LIMIT fault stamped t_4 published after the
    setpoint of tick 4: ticks 5..9 get tick 4's position and tangent at rest."""
    from mill_trajectory.trajectory_node import TrajectoryNode

    traj = TrajectoryNode("trajectory", context=ros_context, parameter_overrides=[
        Parameter("rate_hz", value=100.0)])
    probe = Node("test_probe", context=ros_context)
    got: dict[int, tuple] = {}
    probe.create_subscription(
        rm.msg_type(c.SETPOINT), c.SETPOINT.name,
        lambda m: got.setdefault(rm.stamp_of(m), (rm.xyz(m.position), rm.xyz(m.velocity),
                                                  rm.xyz(m.tangent))), qos.TICK_QOS)
    js = probe.create_publisher(rm.msg_type(c.JOINT_STATES), c.JOINT_STATES.name, qos.TICK_QOS)
    fault = probe.create_publisher(rm.msg_type(c.FAULT), c.FAULT.name, qos.LATCHED_QOS)
    ex = SingleThreadedExecutor(context=ros_context)
    for n in (traj, probe):
        ex.add_node(n)

    def spin_until(cond, timeout_s=10.0):
        end = time.monotonic() + timeout_s
        while not cond() and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.02)
        assert cond()

    try:
        spin_until(lambda: js.get_subscription_count() > 0 and
                   fault.get_subscription_count() > 0)
        stamp = [c.stamp_ns(k, 100.0) for k in range(10)]
        for k in range(10):
            js.publish(rm.joint_state(stamp[k], (0.0, 0.0, 0.0)))
            spin_until(lambda k=k: stamp[k] in got)
            if k == 4:
                fault.publish(rm.fault(stamp[4], "x", "TRAVEL_LIMIT", "test"))
                spin_until(lambda: traj.source.stopped)
        table = traj.source.table
        pos4, _, _, tan4 = table.setpoint(4)
        assert max(abs(v) for v in table.setpoint(4)[1]) > 0  # moving at the fault
        for k in range(5):
            assert got[stamp[k]][0] == table.setpoint(k)[0]
        for k in range(5, 10):
            assert got[stamp[k]] == (pos4, (0.0, 0.0, 0.0), tan4)
    finally:
        for n in (traj, probe):
            ex.remove_node(n)
            n.destroy_node()
