"""`axis_driver` under a lifecycle client that does what `ros2 lifecycle get/set` do (and what
a lifecycle manager does: change_state by transition id)."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import time
from pathlib import Path

import pytest
import rclpy
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetAvailableTransitions, GetState
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from mill_graph.rosenv import executable_path, ros_env

DRIVER = str(executable_path("mill_plant", "axis_driver"))


class LifecycleClient:
    """`ros2 lifecycle get NODE` / `ros2 lifecycle set NODE LABEL`, from rclpy."""

    def __init__(self, node: Node, target: str) -> None:
        self.node = node
        self.executor = SingleThreadedExecutor(context=node.context)
        self.executor.add_node(node)
        self.get_state = node.create_client(GetState, f"{target}/get_state")
        self.change = node.create_client(ChangeState, f"{target}/change_state")
        self.available = node.create_client(GetAvailableTransitions,
                                            f"{target}/get_available_transitions")
        for c in (self.get_state, self.change, self.available):
            assert c.wait_for_service(timeout_sec=20.0), c.srv_name

    def _call(self, client, req):
        fut = client.call_async(req)
        self.executor.spin_until_future_complete(fut, timeout_sec=20.0)
        assert fut.done(), f"no answer from {client.srv_name}"
        return fut.result()

    def get(self) -> str:
        return self._call(self.get_state, GetState.Request()).current_state.label

    def set(self, label: str) -> bool:
        """As `ros2 lifecycle set`: the transition by label among the available ones."""
        avail = self._call(self.available, GetAvailableTransitions.Request())
        ids = {t.transition.label: t.transition.id for t in avail.available_transitions}
        assert label in ids, f"{label} not available from {self.get()}: {sorted(ids)}"
        return self.set_id(ids[label], label)

    def set_id(self, transition_id: int, label: str = "") -> bool:
        req = ChangeState.Request(transition=Transition(id=transition_id, label=label))
        return self._call(self.change, req).success


@pytest.fixture
def client_node(ros_context):
    node = rclpy.create_node("lifecycle_probe", context=ros_context)
    yield node
    node.destroy_node()


def _start(tmp_path: Path, domain_id: int, *params: str) -> subprocess.Popen:
    args = [DRIVER, "--ros-args", "-p", f"stats_file:={tmp_path / 'stats.json'}"]
    for p in params:
        args += ["-p", p]
    return subprocess.Popen(args, env=ros_env(domain_id), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)


def _publishers(node: Node, topic: str, want: int) -> int:
    end = time.monotonic() + 10
    while node.count_publishers(topic) != want and time.monotonic() < end:
        time.sleep(0.05)
    return node.count_publishers(topic)


def _stop(proc: subprocess.Popen) -> str:
    proc.send_signal(signal.SIGINT)
    out = proc.communicate(timeout=20)[0]
    return out


def test_driver_starts_unconfigured_and_follows_lifecycle_set(tmp_path, domain_id, client_node):
    proc = _start(tmp_path, domain_id)
    try:
        lc = LifecycleClient(client_node, "/axis_driver")
        assert lc.get() == "unconfigured"  # autostart defaults to false
        # a manager asking for a transition not valid here: refused, the node lives on
        assert lc.set_id(Transition.TRANSITION_ACTIVATE) is False
        assert proc.poll() is None and lc.get() == "unconfigured"
        assert lc.set("configure") and lc.get() == "inactive"
        assert _publishers(client_node, "/joint_states", 1) == 1
        assert lc.set("cleanup") and lc.get() == "unconfigured"
        assert _publishers(client_node, "/joint_states", 0) == 0  # released on cleanup
        assert lc.set("configure") and _publishers(client_node, "/joint_states", 1) == 1
        assert lc.set("activate") and lc.get() == "active"
        assert lc.set("shutdown") and lc.get() == "finalized"
        assert proc.poll() is None
    finally:
        out = _stop(proc)
    assert proc.returncode == 0, out
    state = json.loads((tmp_path / "stats.json").read_text())["safe_state"]
    assert state == {"amplifiers_enabled": False, "brake_engaged": True,
                     "outputs_v": [0.0, 0.0, 0.0]}
    assert "Traceback" not in out
    # every transition in the log, in order; the refused one named though asked by id only
    said = [ln.split("]: ", 1)[1] for ln in out.splitlines() if "[axis_driver]: " in ln]
    assert "backend sim, waiting for a lifecycle manager (autostart false)" in said[0]
    events = [s.split(":")[0] for s in said
              if s.startswith(("transition", "configured", "activated", "deactivated",
                               "cleaned up", "shut down"))]
    assert events == ["transition 'activate' (3) refused",
                      "configured (unconfigured -> inactive)",
                      "cleaned up (inactive -> unconfigured)",
                      "configured (unconfigured -> inactive)", "activated (inactive -> active)",
                      "shut down", "shut down"], said  # the transition, then SIGINT's


def test_failed_configure_goes_through_on_error_to_a_safe_unconfigured_node(
        tmp_path, domain_id, client_node):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:  # a port nobody serves
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    proc = _start(tmp_path, domain_id, "backend:=udp", f"address:=127.0.0.1:{port}")
    try:
        lc = LifecycleClient(client_node, "/axis_driver")
        assert lc.set("configure") is False
        assert lc.get() == "unconfigured" and proc.poll() is None
        assert _publishers(client_node, "/joint_states", 0) == 0
    finally:
        out = _stop(proc)
    assert proc.returncode == 0, out
    assert "DAQ" in out and "Traceback" not in out
