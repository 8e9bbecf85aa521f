"""`millctl node` keeps the user's discovery settings; `millctl run` sets LOCALHOST unless
`--discovery` says otherwise."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from mill_graph import graph

MILLCTL = str(graph.executable_path("mill_bringup", "millctl"))


def _environ(pid: int) -> dict[str, str]:
    raw = Path(f"/proc/{pid}/environ").read_bytes().split(b"\0")
    return dict(e.decode().split("=", 1) for e in raw if b"=" in e)


def test_millctl_node_keeps_the_users_discovery_range_and_static_peers(domain_id):
    # OFF + a loopback peer: nothing multicasts, wherever the test runs
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain_id), "ROS_AUTOMATIC_DISCOVERY_RANGE": "OFF",
           "ROS_STATIC_PEERS": "127.0.0.1"}
    proc = subprocess.Popen([MILLCTL, "node", "mill_control", "hinf_axis", "--ros-args",
                             "-p", "axis:=x"], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        end = time.monotonic() + 20
        while b"hinf_axis" not in Path(f"/proc/{proc.pid}/cmdline").read_bytes():
            assert proc.poll() is None and time.monotonic() < end
            time.sleep(0.05)
        seen = _environ(proc.pid)  # the exec'ed node keeps the pid
    finally:
        proc.send_signal(signal.SIGINT)
        out = proc.communicate(timeout=20)[0]
    assert seen["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "OFF", out
    assert seen["ROS_STATIC_PEERS"] == "127.0.0.1"
    assert seen["ROS_DOMAIN_ID"] == str(domain_id)


def test_run_environment_is_localhost_unless_told(monkeypatch):
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")
    monkeypatch.setenv("ROS_STATIC_PEERS", "198.18.0.2")
    monkeypatch.setenv("ROS_LOCALHOST_ONLY", "1")
    env = graph.ros_env(42)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST" and env["ROS_DOMAIN_ID"] == "42"
    assert "ROS_LOCALHOST_ONLY" not in env and env["ROS_STATIC_PEERS"] == "198.18.0.2"
    assert graph.ros_env(discovery="SUBNET")["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"
    kept = graph.ros_env(discovery=None)
    assert kept["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET" and kept["ROS_LOCALHOST_ONLY"] == "1"
    with pytest.raises(ValueError, match="discovery must be one of LOCALHOST, SUBNET"):
        graph.ros_env(discovery="subnet")


def test_run_refuses_an_unknown_discovery_range(tmp_path):
    res = subprocess.run([MILLCTL, "run", "thesis_hinf", "--mode", "graph", "--discovery",
                          "WAN"], cwd=tmp_path, capture_output=True, text=True)
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1
    assert "--discovery: invalid choice: 'WAN'" in res.stderr
    assert not (tmp_path / "bags").exists()


def test_params_writes_the_graph_file_and_prints_one_command_per_node(tmp_path):
    out = tmp_path / "p.yaml"
    res = subprocess.run([MILLCTL, "params", "thesis_hinf", "--out", str(out), "--bag",
                          str(tmp_path / "b")], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    lines = [line.split() for line in res.stdout.splitlines()]
    # each line runs as printed: this millctl (by its path when PATH does not find it), `node`
    assert all(cmd[0] in ("millctl", MILLCTL) and cmd[1] == "node" for cmd in lines), lines
    assert all(cmd[-1] == str(out) for cmd in lines)
    names = [cmd[6] for cmd in lines]
    assert names == ["__node:=recorder", "__node:=plant_sim", "__node:=trajectory",
                     "__node:=contour_error"] + [f"__node:=hinf_axis_{a}" for a in "xyz"]
    text = out.read_text()
    assert str(tmp_path / "b") in text and "hinf_axis_z" in text
    again = subprocess.run([MILLCTL, "params", "thesis_hinf", "--out", str(out)],
                           capture_output=True, text=True)
    assert again.returncode == 2 and again.stdout == ""
    assert again.stderr.strip() == f"millctl: error: parameters file exists, refusing to " \
                                   f"overwrite: {out}"
    assert out.read_text() == text
    # without --bag: the run's default bag, bags/<name> under the current directory
    res = subprocess.run([MILLCTL, "params", "thesis_hinf", "--out", "p2.yaml"], cwd=tmp_path,
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert str(tmp_path / "bags" / "thesis_hinf") in (tmp_path / "p2.yaml").read_text()
