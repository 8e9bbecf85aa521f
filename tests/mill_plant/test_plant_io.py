"""PlantIO, the machine side's ROS layer (real rclpy, real DDS): refused parameters, the
endpoints it waits for, and a lockstep clock that starts with tick 0."""

from __future__ import annotations

import time

import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from mill_common import contract as c
from mill_ros import messages as rm
from mill_ros import qos
from mill_ros.params import ParameterError


def plant(ctx, **params):
    from mill_plant.plant_sim_node import PlantSimNode

    return PlantSimNode("plant_sim", context=ctx, parameter_overrides=[
        Parameter(k, value=v) for k, v in params.items()])


@pytest.mark.parametrize(("name", "value", "message"), [
    ("watchdog_ticks", 0, r"parameter watchdog_ticks: must be >= 1, got 0$"),
    ("graph_endpoints", "[1, 2]", "parameter graph_endpoints: expected {topic: "),
])
def test_bad_plant_parameters_are_refused(ros_context, name, value, message):
    with pytest.raises(ParameterError, match=message):
        plant(ros_context, **{name: value})


class Controllers(Node):
    """Answers every /joint_states sample with 0 V on all three axes (stamped alike)."""

    def __init__(self, ctx) -> None:
        super().__init__("test_controllers", context=ctx)
        self.pubs = [self.create_publisher(rm.msg_type(c.COMMANDS[a]), c.COMMANDS[a].name,
                                           qos.TICK_QOS) for a in c.AXES]
        self.stamps: list[int] = []
        self.create_subscription(rm.msg_type(c.JOINT_STATES), c.JOINT_STATES.name,
                                 self.on_js, qos.TICK_QOS)

    def on_js(self, msg) -> None:
        t = rm.stamp_of(msg)
        self.stamps.append(t)
        for p in self.pubs:
            p.publish(rm.command(t, 0.0, False))


def spin_until(ex, cond, timeout_s: float) -> None:
    end = time.monotonic() + timeout_s
    while not cond() and time.monotonic() < end:
        ex.spin_once(timeout_sec=0.02)


def test_a_plant_started_long_before_its_controllers_does_not_trip(ros_context):
    """Lockstep timeout 0.3 s; the controllers come 1 s after the plant: the plant waits for
    them (its graph_endpoints), samples tick 0 then, and runs all 20 ticks without a trip."""
    endpoints = "{" + ", ".join(f"{c.COMMANDS[a].name}: [1, 1]" for a in c.AXES) + \
        f", {c.JOINT_STATES.name}: [1, 1]}}"
    p = plant(ros_context, n_ticks=20, lockstep_timeout_s=0.3, graph_endpoints=endpoints)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(p)
    try:
        spin_until(ex, lambda: False, 1.0)
        assert p.io.stats.ticks == 0  # still waiting for its controllers
        # (its own input subscription is made when the first publisher is discovered)
        assert p.io._waiting_for() == ("/mill/x/command: 0 of 1 publishers, 0 of 1 "
                                       "subscriptions discovered")
        ctl = Controllers(ros_context)
        ex.add_node(ctl)
        spin_until(ex, lambda: p.io.machine.done, 30.0)
        spin_until(ex, lambda: False, 0.5)  # the watchdog timer runs on
        assert p.io.machine.done and len(ctl.stamps) == 20
        assert p.io.safety.faults == []
        ex.remove_node(ctl)
        ctl.destroy_node()
    finally:
        p.on_shutdown()
        ex.remove_node(p)
        p.destroy_node()


def test_a_missing_command_trips_watchdog_after_tick_0(ros_context):
    """No controller for z: tick 0 is sampled (the plant waits only for x and y) and WATCHDOG
    on z follows after lockstep_timeout_s, stamped with tick 0."""
    endpoints = "{" + ", ".join(f"{c.COMMANDS[a].name}: [1, 1]" for a in "xy") + "}"
    p = plant(ros_context, n_ticks=20, lockstep_timeout_s=0.3, graph_endpoints=endpoints)
    got: list[tuple[int, str, str]] = []
    probe = Node("test_fault_probe", context=ros_context)
    probe.create_subscription(rm.msg_type(c.FAULT), c.FAULT.name,
                              lambda m: got.append((rm.stamp_of(m), m.axis, m.code)),
                              qos.LATCHED_QOS)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(p)
    ex.add_node(probe)
    try:
        ctl = Controllers(ros_context)
        ctl.pubs = ctl.pubs[:2]
        ex.add_node(ctl)
        spin_until(ex, lambda: bool(got), 20.0)
        assert got == [(p.io.machine.t_ns(0), "z", "WATCHDOG")]
        assert p.io.machine.k == 0
        ex.remove_node(ctl)
        ctl.destroy_node()
    finally:
        p.on_shutdown()
        for n in (p, probe):
            ex.remove_node(n)
            n.destroy_node()


def test_tick_0_waits_for_every_nodes_readiness_report(ros_context):
    """The plan: one other node (one mill/ready publisher) whose setpoint input must match one
    publisher. Its report of 0 matched holds tick 0 back although every endpoint is
    discovered; its report of 1 lets the plant sample (mill_common.readiness)."""
    from std_msgs.msg import String

    from mill_common.readiness import ready_report

    endpoints = f"{{{c.READY.name}: [1, 1], {c.SETPOINT.name}: [1, 1]}}"
    p = plant(ros_context, n_ticks=20, lockstep_timeout_s=30.0, graph_endpoints=endpoints)
    other = Node("test_other", context=ros_context)
    other.create_publisher(rm.msg_type(c.SETPOINT), c.SETPOINT.name, qos.TICK_QOS)
    ready = other.create_publisher(String, c.READY.name, qos.LATCHED_QOS)
    ex = SingleThreadedExecutor(context=ros_context)
    for n in (p, other):
        ex.add_node(n)
    try:
        ready.publish(String(data=ready_report("/test_other", {}, {c.SETPOINT.name: 0})))
        spin_until(ex, lambda: False, 1.5)
        assert p.io.stats.ticks == 0
        assert p.io.unready() == ["/test_other: /mill/setpoint matched 0 of 1 publishers"]
        # what the plant logs after 2 s (then every 10 s) while tick 0 waits
        assert p.io._waiting_for() == ("the nodes' readiness: /test_other: /mill/setpoint "
                                       "matched 0 of 1 publishers")
        ready.publish(String(data=ready_report("/test_other", {}, {c.SETPOINT.name: 1})))
        spin_until(ex, lambda: p.io.stats.ticks > 0, 20.0)
        assert p.io.stats.ticks == 1 and p.io.unready() == []
    finally:
        p.on_shutdown()
        for n in (p, other):
            ex.remove_node(n)
            n.destroy_node()



def test_a_named_plan_waits_for_its_node_not_for_any_report(ros_context):
    """The plan names the node that reports (`ready_nodes`): a fully matched report of
    another node (which a count would take for it) leaves tick 0 waiting for the named
    node's own report; that report lets the plant sample."""
    from std_msgs.msg import String

    from mill_common.readiness import ready_report

    endpoints = f"{{{c.READY.name}: [1, 1]}}"
    p = plant(ros_context, n_ticks=20, lockstep_timeout_s=30.0, graph_endpoints=endpoints,
              ready_nodes="test_named")
    named, extra = Node("test_named", context=ros_context), Node("test_extra",
                                                                 context=ros_context)
    pubs = {n: n.create_publisher(String, c.READY.name, qos.LATCHED_QOS) for n in (named, extra)}
    ex = SingleThreadedExecutor(context=ros_context)
    for n in (p, named, extra):
        ex.add_node(n)
    try:
        pubs[extra].publish(String(data=ready_report("/test_extra", {}, {})))
        spin_until(ex, lambda: "/test_extra" in p.io._ready, 20.0)
        spin_until(ex, lambda: False, 0.5)
        assert p.io.stats.ticks == 0
        assert p.io.unready() == ["no report from /test_named"]
        pubs[named].publish(String(data=ready_report("/test_named", {}, {})))
        spin_until(ex, lambda: p.io.stats.ticks > 0, 20.0)
        assert p.io.stats.ticks == 1 and p.io.unready() == []
    finally:
        p.on_shutdown()
        for n in (p, named, extra):
            ex.remove_node(n)
            n.destroy_node()


BURST = """
import sys, time
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from std_msgs.msg import String
from mill_common.readiness import ready_report
from mill_ros import qos
ctxs = [Context() for _ in range(4)]  # four DDS participants, as four node processes
for ctx in ctxs:
    rclpy.init(context=ctx)
nodes = [Node(f"test_node{i}", context=ctx) for i, ctx in enumerate(ctxs)]
pubs = [n.create_publisher(String, "/mill/ready", qos.LATCHED_QOS) for n in nodes]
end = time.monotonic() + 10.0
while any(p.get_subscription_count() < 1 for p in pubs) and time.monotonic() < end:
    time.sleep(0.02)
for i, p in enumerate(pubs):  # one node settles, then the next (staggered starts)
    for k in range(6):
        p.publish(String(data=ready_report(f"/test_node{i}", {"/x": k}, {})))
    time.sleep(0.05)
print("published", flush=True)
sys.stdin.read()  # latched: stay until the test is done
"""


def test_a_burst_of_reports_before_the_plant_spins_keeps_every_nodes_report(ros_context):
    """Four nodes (participants of another process) publish 6 reports each, one node after
    the other, while the plant does not spin yet: 24 samples. The plant's reader keeps them
    all, so it hears all four nodes and samples tick 0. A KEEP_LAST 10 reader (one queue
    for every publisher of the keyless topic) kept the newest 10 only, lost the two nodes
    that settled first, and the graph never started."""
    import subprocess
    import sys

    endpoints = f"{{{c.READY.name}: [4, 1]}}"
    p = plant(ros_context, n_ticks=20, lockstep_timeout_s=30.0, graph_endpoints=endpoints)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(p)
    proc = subprocess.Popen([sys.executable, "-c", BURST], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None and proc.stdout.readline() == "published\n"
        time.sleep(0.5)  # every sample delivered into the plant's reader, none taken yet
        spin_until(ex, lambda: p.io.stats.ticks > 0, 20.0)
        assert sorted(p.io._ready) == [f"/test_node{i}" for i in range(4)]
        assert all(r["publishes"] == {"/x": 5} for r in p.io._ready.values())
        assert p.io.stats.ticks == 1
    finally:
        proc.communicate(timeout=10)
        p.on_shutdown()
        ex.remove_node(p)
        p.destroy_node()
