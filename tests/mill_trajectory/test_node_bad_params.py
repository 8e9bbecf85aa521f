"""The trajectory node started by hand with hostile parameters (the real executable): one
`trajectory: error: ...` line, exit status 2, no traceback, within a bound."""

from __future__ import annotations

import os
import subprocess

import pytest

from mill_graph.rosenv import executable_path

TRAJECTORY = str(executable_path("mill_trajectory", "trajectory"))


def _laughs_path() -> str:
    """A polyline whose points are a billion laughs: 10^9 nodes from under 500 bytes."""
    anchors = ["x0: &a0 [0.0, 0.0, 0.0]"] + [
        f"x{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]" for i in range(1, 9)]
    return ("{type: polyline, " + ", ".join(anchors)
            + f", points_mm: [{', '.join(['*a8'] * 9)}]}}")


@pytest.mark.parametrize(("args", "message"), [
    pytest.param(["-p", "path:={type: [x]}"],
                 "trajectory: error: --ros-args: failed to initialize rcl: Couldn't parse "
                 "parameter override rule: '-p path:={type: [x]}'. Error: Unknown YAML event",
                 id="path-a-map-rcl-refuses"),
    pytest.param(["-p", "path:='{type: [x]}'"],
                 "trajectory: error: parameter path: path.type: expected a string (one of: "
                 "arc, hold, inclined_circle, line, polyline, square), got list ['x']",
                 id="path-type-a-list"),
    pytest.param(["-p", f"path:='{_laughs_path()}'"],
                 "trajectory: error: parameter path: path:1: aliases repeat more than 10000 "
                 "nodes (the limit of a document: write the values out)",
                 id="path-billion-laughs"),
    pytest.param(["-p", "feed_m_s:=1.0e-12"],
                 "trajectory: error: parameter path: sampling the path: 1.57e+13 ticks needs "
                 "about 3015.9 TB of memory, ", id="feed-1e-12-m-s"),
])
def test_a_hostile_parameter_is_one_line_and_exit_2(domain_id, args, message):
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain_id),
           "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    r = subprocess.run([TRAJECTORY, "--ros-args", *args], env=env, capture_output=True,
                       text=True, timeout=60)
    assert "Traceback" not in r.stderr, r.stderr
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip().startswith(message) and len(r.stderr.strip().splitlines()) == 1
