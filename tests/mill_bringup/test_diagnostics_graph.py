"""/diagnostics from the machine side and the controllers, recorded in the bag; a lone node
says through the rclpy logger (so /rosout has it) which inputs have no publisher yet."""

from __future__ import annotations

import signal
import subprocess
import time

import numpy as np
import pytest
import rclpy
from rcl_interfaces.msg import Log
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from mill_bag.bagio import raw_messages, read_run, typestore
from mill_common import contract as c
from mill_graph import graph
from mill_graph.rosenv import executable_path, ros_env
from mill_sim.scenario import load_scenario

HINF = str(executable_path("mill_control", "hinf_axis"))


def test_graph_bag_records_the_nodes_diagnostics(tmp_path, scenario_file, domain_id):
    scn = load_scenario(str(scenario_file("diag", extra="duration_s: 1.5\n")))
    nodes = graph.plan(scn, tmp_path / "bag")
    graph.run_processes(nodes, tmp_path, 120, domain_id)
    msgs = raw_messages(tmp_path / "bag").get(c.DIAGNOSTICS.name, [])
    ts = typestore()
    statuses = {}
    for _, data in msgs:
        arr = ts.deserialize_cdr(bytes(data), c.DIAGNOSTICS.msgtype)
        assert arr.header.frame_id == "machine"
        for s in arr.status:
            statuses.setdefault(s.name, []).append(s)
    assert {"plant_sim: machine side", "hinf_axis_x: axis x controller",
            "hinf_axis_y: axis y controller", "hinf_axis_z: axis z controller",
            "contour_error: contour"} <= set(statuses)
    plant = statuses["plant_sim: machine side"][-1]
    values = {kv.key: kv.value for kv in plant.values}
    assert plant.level == 0 and values["faults"] == "none"  # OK
    assert 0 < int(values["ticks"]) <= 1500 and "command latency p50 (s)" in values
    ctrl = {kv.key: kv.value for kv in statuses["hinf_axis_x: axis x controller"][-1].values}
    assert ctrl["axis"] == "x" and float(ctrl["saturation share in period (%)"]) == 0.0
    # the contour node's largest contour error is the bag's own /mill/contour_error maximum
    contour = {kv.key: kv.value for kv in statuses["contour_error: contour"][-1].values}
    run = read_run(tmp_path / "bag")
    n = int(contour["ticks"])
    assert 0 < n <= 1500 and contour["cross-coupled"] == "false"
    assert float(contour["max contour error (um)"]) == pytest.approx(
        float(f"{np.nanmax(run.contour_magnitude[:n]) * 1e6:.6g}"), rel=1e-12)


@pytest.fixture
def rosout(ros_context):
    node = rclpy.create_node("rosout_probe", context=ros_context)
    got: list[Log] = []
    # /rosout is transient-local (rcl keeps the last 10 s): a late match still gets the line
    node.create_subscription(Log, "/rosout", got.append, QoSProfile(
        depth=1000, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    yield ex, got
    ex.shutdown()
    node.destroy_node()


def test_lone_node_logs_once_what_it_waits_for(rosout, domain_id):
    ex, got = rosout
    proc = subprocess.Popen([HINF, "--ros-args", "-p", "axis:=z"], env=ros_env(domain_id),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        end = time.monotonic() + 6.0  # well under the 10 s repeat
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
    finally:
        proc.send_signal(signal.SIGINT)
        out = proc.communicate(timeout=20)[0]
    want = "waiting for inputs: no publisher yet on /joint_states, /mill/setpoint"
    assert [m.msg for m in got if m.msg.startswith("waiting")] == [want], [m.msg for m in got]
    assert out.count(want) == 1, out
