"""How a node process stops (mill_ros.spin, graph.stop_processes): SIGUSR1 writes every
thread's stack to its log; a DDS teardown that hangs holding the GIL is cut short by the
kernel's alarm, with the stacks in the log, and the runner counts that as a stop; a node that
does not stop at all is asked for its stacks before it is killed. Real processes, real rclpy."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

from mill_graph import graph
from mill_graph.rosenv import executable_path, ros_env

HINF = str(executable_path("mill_control", "hinf_axis"))

# A node executable (main_for) whose teardown or closer hangs, as a DDS teardown once did.
STUCK = """\
import ctypes, sys, time
from rclpy.node import Node
from mill_ros.spin import main_for

stuck_in = sys.argv.pop(1)  # the test's own argument: the node gets only ROS arguments

class Stuck(Node):
    def __init__(self, name, **kw):
        super().__init__(name, **kw)
        self.get_logger().info("up")

    if stuck_in == "teardown":
        def destroy_node(self):
            ctypes.PyDLL(None).sleep(60)  # C code holding the GIL: no Python timer runs
            super().destroy_node()
    else:
        def on_shutdown(self):
            time.sleep(60)  # a closer that never returns

main_for(Stuck, "stuck")
"""


def _start(cmd: list[str], log: Path, domain_id: int) -> subprocess.Popen:
    with open(log, "wb") as fh:  # the child keeps its own copy of the descriptor
        return subprocess.Popen(cmd, env=ros_env(domain_id), stdout=fh,
                                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)


def _wait_for(log: Path, text: str, p: subprocess.Popen, timeout_s: float = 60) -> None:
    end = time.monotonic() + timeout_s
    while text not in log.read_text(errors="replace"):
        assert p.poll() is None, log.read_text(errors="replace")
        assert time.monotonic() < end, log.read_text(errors="replace")
        time.sleep(0.05)


def test_sigusr1_logs_the_stacks_and_sigint_still_stops(tmp_path, domain_id):
    log = tmp_path / "hinf.log"
    p = _start([HINF, "--ros-args", "-p", "axis:=z"], log, domain_id)
    try:
        _wait_for(log, "waiting for inputs", p)
        p.send_signal(signal.SIGUSR1)
        _wait_for(log, "in run_nodes", p, 20)
        p.send_signal(signal.SIGINT)
        assert p.wait(20) == 0
    finally:
        p.kill()
    out = log.read_text()
    assert "most recent call first" in out and "spin.py" in out, out


def test_a_teardown_hanging_with_the_gil_is_cut_short_and_counts_as_stopped(tmp_path,
                                                                           domain_id):
    log = tmp_path / "stuck.log"
    p = _start([sys.executable, "-c", STUCK, "teardown"], log, domain_id)
    try:
        _wait_for(log, "up", p)
        graph.stop_processes([p], timeout_s=10.0)  # the runner's stop, as after a run
    finally:
        p.kill()
    out = log.read_text()
    assert p.returncode == graph.TEARDOWN_CUT and p.returncode in graph.STOPPED, out
    assert "Timeout (0:00:03)!" in out and "in destroy_node" in out, out


def test_a_node_that_does_not_stop_gives_its_stacks_then_is_killed(tmp_path, domain_id):
    log = tmp_path / "stuck.log"
    p = _start([sys.executable, "-c", STUCK, "closer"], log, domain_id)
    try:
        _wait_for(log, "up", p)
        graph.stop_processes([p], timeout_s=1.0)
    finally:
        p.kill()
    out = log.read_text()
    assert p.returncode == -signal.SIGKILL and p.returncode not in graph.STOPPED
    assert "in on_shutdown" in out, out
