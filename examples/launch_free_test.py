"""A test script without launch files: start a node as `millctl params` prints it, check it
with plain rclpy (default QoS).

    .venv/bin/python examples/launch_free_test.py [--domain-id N]

Exit status 0 when every check holds, 1 (with the reason) when one fails. The test suite runs
this file as it is.

What it does:
1. `millctl params thesis_hinf --out DIR/params.yaml` writes the parameters file the graph
   would get (a section per node) and prints one command per node; the script takes the
   line of `hinf_axis_x` and runs it as printed, in its own ROS domain, discovery on this
   host only (`ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`).
2. It stands in for the machine and the trajectory: a default-QoS rclpy publisher on
   `/joint_states` (sensor_msgs/JointState, positions in m) and one on `/mill/setpoint`
   (mill_msgs/Setpoint, m), both stamped with the tick's time.
3. It waits until the controller says its inputs have matched, from the controller's own
   readiness report on `/mill/ready` (below), instead of sleeping; then it sends 50 ticks, one
   at a time, and checks that `/mill/x/command` (mill_msgs/AxisCommand, V) answers each tick
   with that tick's stamp, acting on r - y.

The `mill/ready` rule: in a graph the plant samples tick 0 only when every planned node has
reported on `mill/ready` (std_msgs/String, latched; JSON from
`mill_common.readiness.ready_report`: per topic, the endpoints it has matched) that its
publishers and input subscriptions have matched what the plan expects. A node started in
place of one of the graph's (a controller under test, a driver of your own) must publish that
report, or the plant, started by hand, must be told not to wait for it (its `ready_nodes`
and `graph_endpoints` parameters). No plant runs here, so nothing waits; the script only
reads the report.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from mill_msgs.msg import AxisCommand, Setpoint

RATE_HZ = 1000.0
T0_NS = 1_000_000_000
TICKS = 50


def _millctl() -> str:
    """The millctl beside this interpreter (the venv's), else the one on PATH."""
    here = Path(sys.executable).parent / "millctl"
    return str(here) if here.is_file() else "millctl"


def _stamp(msg, t_ns: int) -> None:
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
    msg.header.frame_id = "machine"


def _node_command(workdir: Path, name: str) -> list[str]:
    """The command `millctl params` prints for node `name`."""
    out = subprocess.run([_millctl(), "params", "thesis_hinf", "--out",
                          str(workdir / "params.yaml"), "--bag", str(workdir / "bag")],
                         capture_output=True, text=True, check=True).stdout
    for line in out.splitlines():
        if f"__node:={name} " in line:
            return shlex.split(line)
    raise SystemExit(f"launch_free_test: millctl params printed no line for {name}")


def check(domain_id: int) -> str | None:
    """Run the check; None when it holds, else what failed."""
    os.environ["ROS_DOMAIN_ID"] = str(domain_id)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    with tempfile.TemporaryDirectory() as tmp:
        cmd = _node_command(Path(tmp), "hinf_axis_x")
        node_proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True)
        ctx = rclpy.context.Context()
        rclpy.init(context=ctx)
        node = rclpy.create_node("launch_free_probe", context=ctx)
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        try:
            return _drive(node, executor, node_proc)
        finally:
            executor.shutdown()
            node.destroy_node()
            rclpy.shutdown(context=ctx)
            node_proc.send_signal(signal.SIGINT)
            try:
                node_proc.communicate(timeout=20)
            except subprocess.TimeoutExpired:
                node_proc.kill()
                node_proc.communicate()


def _drive(node, executor, node_proc: subprocess.Popen) -> str | None:
    got: list[AxisCommand] = []
    reports: dict[str, dict] = {}
    js = node.create_publisher(JointState, "/joint_states", 10)  # rclpy's default QoS
    sp = node.create_publisher(Setpoint, "/mill/setpoint", 10)
    node.create_subscription(AxisCommand, "/mill/x/command", got.append, 10)
    latched = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)

    def on_report(msg: String) -> None:
        doc = json.loads(msg.data)
        reports[doc["node"]] = doc

    node.create_subscription(String, "/mill/ready", on_report, latched)

    def inputs_matched() -> bool:
        r = reports.get("/hinf_axis_x")
        return (r is not None and r["subscribes"].get("/joint_states", 0) >= 1
                and r["subscribes"].get("/mill/setpoint", 0) >= 1
                and node.count_publishers("/mill/x/command") >= 1)

    end = time.monotonic() + 60
    while not inputs_matched():
        if node_proc.poll() is not None:
            return f"hinf_axis_x exited with status {node_proc.returncode} before matching"
        if time.monotonic() > end:
            return "hinf_axis_x did not report its inputs matched within 60 s"
        executor.spin_once(timeout_sec=0.05)
    for k in range(TICKS):
        t = T0_NS + round(k * 1e9 / RATE_HZ)
        y = JointState(name=["x", "y", "z"], position=[0.0, 0.0, 0.0])
        _stamp(y, t)
        r = Setpoint()
        _stamp(r, t)
        r.position.x = 1e-6 * k  # 1 um per tick along x
        js.publish(y)
        sp.publish(r)
        deadline = time.monotonic() + 10
        while len(got) < k + 1 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        if len(got) < k + 1:
            return f"no command for tick {k} within 10 s"
    stamps = [g.header.stamp.sec * 1_000_000_000 + g.header.stamp.nanosec for g in got]
    want = [T0_NS + round(k * 1e9 / RATE_HZ) for k in range(TICKS)]
    if stamps != want:
        return "the commands do not carry their ticks' stamps"
    if not (got[0].effort == 0.0 and got[-1].effort > 0.0):
        return f"the law does not act on r - y: u_0 = {got[0].effort}, u_end = {got[-1].effort}"
    return None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--domain-id", type=int, default=42, help="ROS domain of the check")
    failure = check(ap.parse_args().domain_id)
    if failure:
        print(f"launch_free_test: FAILED: {failure}", file=sys.stderr)
        return 1
    print(f"launch_free_test: hinf_axis_x answered {TICKS} ticks of a default-QoS publisher")
    return 0


if __name__ == "__main__":
    sys.exit(main())
