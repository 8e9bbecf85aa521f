"""Nodes say what they are: one configuration line at start, arguments outside --ros-args
refused in one line, machine-readable log lines that are valid JSON."""

from __future__ import annotations

import json
import signal
import subprocess
import time

import pytest

from mill_graph.rosenv import executable_path, ros_env


def _start(pkg: str, exe: str, *args: str, domain_id: int) -> subprocess.Popen:
    return subprocess.Popen([str(executable_path(pkg, exe)), *args], env=ros_env(domain_id),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _lines_until(proc: subprocess.Popen, marker: str, timeout_s: float = 60) -> list[str]:
    """The node's output lines up to the first holding `marker`, then SIGINT and the rest."""
    lines: list[str] = []
    end = time.monotonic() + timeout_s
    assert proc.stdout is not None
    for line in proc.stdout:
        lines.append(line.rstrip("\n"))
        if marker in line or time.monotonic() > end:
            break
    proc.send_signal(signal.SIGINT)
    rest = proc.communicate(timeout=30)[0]
    return lines + rest.splitlines()


@pytest.mark.parametrize(("pkg", "exe"), [("mill_control", "hinf_axis"),
                                          ("mill_trajectory", "trajectory"),
                                          ("mill_plant", "plant_sim")])
def test_arguments_outside_ros_args_are_refused_in_one_line(pkg, exe, domain_id):
    res = subprocess.run([str(executable_path(pkg, exe)), "-p", "axis:=y"],
                         env=ros_env(domain_id), capture_output=True, text=True, timeout=60)
    assert res.returncode == 2
    assert res.stdout == ""
    assert res.stderr.splitlines() == [
        f"{exe}: error: unexpected argument '-p': node arguments go after --ros-args "
        "(e.g. --ros-args -p axis:=y)"]


def test_an_axis_controller_logs_its_axis_law_and_rate(domain_id):
    proc = _start("mill_control", "hinf_axis", "--ros-args", "-p", "axis:=y", "-p",
                  "rate_hz:=500", domain_id=domain_id)
    lines = _lines_until(proc, "Hz")
    assert any(line.endswith("[hinf_axis]: axis y, H-infinity controller file published_hinf "
                             "(tustin), 500 Hz") for line in lines), lines


def test_the_trajectory_names_the_default_path_it_plans(domain_id):
    proc = _start("mill_trajectory", "trajectory", domain_id=domain_id)
    lines = _lines_until(proc, "s of motion")
    line = next(x for x in lines if "s of motion" in x)
    assert "(the default path: no scenario_text or path given), 1000 Hz, 10239 ticks" in line


def test_the_plants_run_figures_line_is_json(domain_id):
    """Stopped before any tick, the plant has no latencies: the line says null, not NaN."""
    proc = _start("mill_plant", "plant_sim", domain_id=domain_id)
    lines = _lines_until(proc, "waiting for")
    assert any("backend sim" in x and "1000 Hz" in x for x in lines), lines
    figures = next(x for x in lines if "run figures: " in x).split("run figures: ", 1)[1]

    def refuse(name: str) -> None:
        raise ValueError(f"not JSON: {name}")

    doc = json.loads(figures, parse_constant=refuse)
    assert doc["ticks"] == 0 and doc["latency_p50_s"] is None
