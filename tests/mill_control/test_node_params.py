"""Node parameters as a ROS 2 user meets them (real processes, real rclpy services): `y` for
the axis, fixed default node names, `-r __node:=`, `/**:` and per-node params-file sections,
read-only start parameters, real ranges and listed choices, an integer for a double."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
import rclpy
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import DescribeParameters, GetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from mill_graph.rosenv import executable_path

HINF = str(executable_path("mill_control", "hinf_axis"))


@pytest.fixture
def ros_env(domain_id):
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain_id),
           "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "PYTHONUNBUFFERED": "1"}
    env.pop("ROS_LOCALHOST_ONLY", None)
    return env


@pytest.fixture
def client(ros_env, monkeypatch):
    for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE"):
        monkeypatch.setenv(k, ros_env[k])
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx)
    node = Node("test_param_client", context=ctx)
    yield node
    node.destroy_node()
    rclpy.shutdown(context=ctx)


def call(node: Node, srv_type, name: str, request, timeout_s: float = 60.0):
    cli = node.create_client(srv_type, name)
    ex = SingleThreadedExecutor(context=node.context)
    ex.add_node(node)
    try:
        end = time.monotonic() + timeout_s
        while not cli.wait_for_service(timeout_sec=0.2):
            assert time.monotonic() < end, f"no service {name}"
        fut = cli.call_async(request)
        while not fut.done():
            ex.spin_once(timeout_sec=0.1)
            assert time.monotonic() < end, f"no answer from {name}"
        return fut.result()
    finally:
        ex.remove_node(node)
        ex.shutdown()
        node.destroy_client(cli)


def values(node: Node, node_name: str, names: list[str]) -> list:
    res = call(node, GetParameters, f"/{node_name}/get_parameters",
               GetParameters.Request(names=names))
    out = []
    for v in res.values:
        out.append({ParameterType.PARAMETER_STRING: v.string_value,
                    ParameterType.PARAMETER_DOUBLE: v.double_value,
                    ParameterType.PARAMETER_INTEGER: v.integer_value,
                    ParameterType.PARAMETER_BOOL: v.bool_value}.get(v.type))
    return out


def start(args: list[str], env: dict, log: Path) -> subprocess.Popen:
    with open(log, "wb") as fh:
        return subprocess.Popen([HINF, "--ros-args", *args], env=env, stdout=fh,
                                stderr=subprocess.STDOUT)


def stop(procs: list[subprocess.Popen]) -> None:
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    for p in procs:
        try:
            p.wait(20)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def test_axis_from_the_command_line_names_and_params_files(tmp_path, ros_env, client):
    params = tmp_path / "params.yaml"
    params.write_text("/**:\n  ros__parameters:\n    rate_hz: 500\n"
                      "hinf_axis_z:\n  ros__parameters:\n    axis: z\n")
    runs = {  # node name -> arguments after --ros-args
        "hinf_axis": ["-p", "axis:=x"],  # the fixed default name
        "hinf_axis_y": ["-r", "__node:=hinf_axis_y", "-p", "axis:=y"],
        "hinf_axis_big_y": ["-r", "__node:=hinf_axis_big_y", "-p", "axis:=Y"],
        "hinf_axis_z": ["-r", "__node:=hinf_axis_z", "--params-file", str(params)],
    }
    procs = [start(a, ros_env, tmp_path / f"{n}.log") for n, a in runs.items()]
    try:
        got = {n: values(client, n, ["axis", "rate_hz"]) for n in runs}
        assert got == {"hinf_axis": ["x", 1000.0], "hinf_axis_y": ["y", 1000.0],
                       "hinf_axis_big_y": ["y", 1000.0], "hinf_axis_z": ["z", 500.0]}
        desc = call(client, DescribeParameters, "/hinf_axis_z/describe_parameters",
                    DescribeParameters.Request(names=["axis", "rate_hz"]))
        axis, rate = desc.descriptors
        assert axis.read_only and rate.read_only
        assert "one of: x, y, z" in axis.additional_constraints
        assert axis.type == ParameterType.PARAMETER_STRING
        assert rate.type == ParameterType.PARAMETER_DOUBLE and "Hz" in rate.description
        assert rate.floating_point_range[0].from_value == 1.0  # the loader's rate range
        assert rate.floating_point_range[0].to_value == 1e6
        for p in procs:
            assert p.poll() is None
    finally:
        stop(procs)
    for n, p in zip(runs, procs):
        log = (tmp_path / f"{n}.log").read_text()
        assert p.returncode == 0, log
        assert "error" not in log.lower(), log
    assert "as 'y'" in (tmp_path / "hinf_axis_y.log").read_text()


@pytest.mark.parametrize(("args", "message"), [
    (["-p", "axis:=w"], "hinf_axis: error: parameter axis: 'w' is not one of: x, y, z"),
    (["-p", "rate_hz:=-5"], "hinf_axis: error: parameter rate_hz: must be >= 1 and <= 1e+06, "
                            "got -5.0"),
    (["-p", "rate_hz:=fast"], "hinf_axis: error: parameter rate_hz: expected a number, got "
                              "'fast'"),
])
def test_bad_parameters_are_one_line_and_exit_2(tmp_path, ros_env, args, message):
    r = subprocess.run([HINF, "--ros-args", *args], env=ros_env, capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2
    assert r.stderr.strip() == message, r.stderr
