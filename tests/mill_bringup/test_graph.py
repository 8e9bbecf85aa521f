"""The node graph: ament layout, lockstep bags identical to offline, the swappable plant,
parameter errors, and the recorder's completeness, SIGINT and SIGKILL behaviour."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from ament_index_python.packages import get_package_prefix

from mill_bag.bagio import compare_bags, read_run
from mill_common import contract as c
from mill_graph import graph
from mill_sim.scenario import load_scenario

from .conftest import CCPID, HINF

MILLCTL = str(graph.executable_path("mill_bringup", "millctl"))  # ament index
EXECUTABLES = {
    "mill_trajectory": ["trajectory"],
    "mill_plant": ["plant_sim", "axis_driver"],
    "mill_control": ["hinf_axis", "pid_axis", "contour_error"],
    "mill_bag": ["recorder"],
    "mill_graph": ["manager", "path_viewer"],
    "mill_bringup": ["recorder", "manager", "path_viewer", "millctl"],
}


def millctl(*args: str, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([MILLCTL, *args], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout)


def contract_topics(cross_coupled: bool) -> list[str]:
    return [t.name for t in c.tick_topics(cross_coupled)] + [c.SCENARIO.name]


def offered_qos(bag: Path) -> dict[str, list]:
    """topic -> offered_qos_profiles of metadata.yaml (every topic with messages)."""
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    return {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"]
            for t in meta["topics_with_message_count"] if t["message_count"]}


def test_executables_are_where_ros2_run_finds_them():
    for package, exes in EXECUTABLES.items():
        prefix = Path(get_package_prefix(package))
        assert (prefix / "share" / "ament_index" / "resource_index" / "packages" /
                package).is_file()
        assert (prefix / "share" / package / "package.xml").is_file()
        for exe in exes:
            path = prefix / "lib" / package / exe
            assert path.is_file() and os.access(path, os.X_OK), path
            assert graph.executable_path(package, exe) == path


@pytest.mark.parametrize(("mode", "controller"), [("graph", HINF), ("composed", CCPID)])
def test_lockstep_graph_bag_equals_offline_bag(tmp_path, scenario_file, domain_id, mode,
                                               controller):
    scn = scenario_file("lock", controller=controller,
                        extra="disturbance:\n  - {type: noise, rms_um: 1, bandwidth_hz: 40}\n")
    off = millctl("run", str(scn), "--mode", "offline", "--out", str(tmp_path / "off"),
                  "--no-plots", "--json", cwd=tmp_path)
    assert off.returncode == 0, off.stderr
    on = millctl("run", str(scn), "--mode", mode, "--out", str(tmp_path / "on"), "--no-plots",
                 "--json", "--domain-id", str(domain_id), cwd=tmp_path)
    assert on.returncode == 0, on.stderr
    cross = controller is CCPID
    assert compare_bags(tmp_path / "off", tmp_path / "on", contract_topics(cross)) == []
    # offline bags store the QoS the graph's publishers offer, as the recorder discovers it
    on_qos = offered_qos(tmp_path / "on")
    assert offered_qos(tmp_path / "off") == {t: on_qos[t] for t in contract_topics(cross)}
    summary = json.loads(on.stdout)
    # a scenario that really tracks: neither idle nor saturated
    for a in "xy":
        assert 0.5 < summary["rms_um"][a] < 100
        assert summary["saturation_percent"][a] == 0.0
    n = load_scenario(str(scn)).n_ticks
    assert summary["n_ticks"] == n
    # progress as every mode shows it, off a terminal a line per 10 %, ending at 100 %
    for run in (off, on):
        shown = [ln for ln in run.stderr.splitlines() if ln.startswith("lock: ") and "%" in ln]
        assert shown and shown[-1].startswith(f"lock: 100% ({n}/{n} ticks"), run.stderr
        assert all(" ticks" in ln for ln in shown)


def test_axis_driver_on_the_sim_backend_gives_the_plant_sim_bag(tmp_path, scenario_file,
                                                                 domain_id):
    scn = scenario_file("drv", extra="duration_s: 0.4\n")
    for plant in ("plant_sim", "axis_driver"):
        r = millctl("run", str(scn), "--mode", "graph", "--plant", plant, "--out",
                    str(tmp_path / plant), "--no-plots", "--domain-id", str(domain_id),
                    cwd=tmp_path)
        assert r.returncode == 0, r.stderr
    assert compare_bags(tmp_path / "plant_sim", tmp_path / "axis_driver",
                        contract_topics(False)) == []
    assert len(read_run(tmp_path / "axis_driver").stamps_ns) == 400


@pytest.mark.parametrize(("args", "message"), [
    (["mill_control", "hinf_axis", "--ros-args", "-p", "axis:=w"],
     "parameter axis: 'w' is not one of: x, y, z"),
    (["mill_control", "pid_axis", "--ros-args", "-p", "rate_hz:=-1000.0"],
     "parameter rate_hz: must be >= 1 and <= 1e+06, got -1000.0"),
    (["mill_control", "hinf_axis", "--ros-args", "-p", "controller_file:=/no/such.yaml"],
     "controller file not found: /no/such.yaml"),
    (["mill_plant", "plant_sim", "--ros-args", "-p", "model:=no_such_model"],
     "unknown machine model 'no_such_model'"),
])
def test_bad_parameters_fail_at_start_with_one_line(tmp_path, domain_id, args, message):
    env = graph.ros_env(domain_id)
    r = subprocess.run([MILLCTL, "node", *args], cwd=tmp_path, capture_output=True, text=True,
                       timeout=60, env=env)
    assert r.returncode == 2
    errors = [line for line in r.stderr.splitlines() if "error" in line]
    assert len(errors) == 1 and message in errors[0], r.stderr


def _start(tmp_path: Path, scenario: Path, domain_id: int, realtime: bool):
    scn = load_scenario(str(scenario))
    bag = tmp_path / "bag"
    nodes = graph.plan(scn, bag, realtime=realtime, stats_file=tmp_path / "stats.json")
    procs, logs = graph.start_processes(nodes, tmp_path, domain_id)
    return scn, bag, procs, logs


def _wait_for(pred, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.05)
    return False


def test_recorder_loses_nothing_at_1khz_in_real_time(tmp_path, scenario_file, domain_id):
    scn, bag, procs, logs = _start(tmp_path, scenario_file("rt", extra="duration_s: 2.0\n"),
                                   domain_id, realtime=True)
    try:
        assert _wait_for(lambda: procs["recorder"].poll() is not None, 120), \
            logs["recorder"].read_text()
    finally:
        graph.stop_processes(list(procs.values()))
    stats = json.loads((tmp_path / "stats.json").read_text())
    run = read_run(bag)
    # every sample the plant published is in the bag, on every topic, once
    assert stats["ticks"] >= scn.n_ticks
    assert len(run.stamps_ns) == scn.n_ticks
    assert (run.stamps_ns[1:] - run.stamps_ns[:-1] == 1_000_000).all()
    from mill_bag.bagio import raw_messages

    msgs = raw_messages(bag)
    for topic in (c.JOINT_STATES, c.DISTURBANCE, c.TRUE_POSITION):
        assert len(msgs[topic.name]) == scn.n_ticks, topic
    # a command may miss its tick in real time (the plant holds the last one): what the
    # controllers published is in the bag, and the plant counted the misses
    for a in c.AXES:
        stamps = [t for t, _ in msgs[c.COMMANDS[a].name]]
        assert len(stamps) == len(set(stamps))
        assert len(stamps) + stats["deadline_misses"][a] >= scn.n_ticks


def test_sigint_closes_a_valid_bag_and_sigkill_is_recoverable(tmp_path, scenario_file,
                                                             domain_id):
    scn, bag, procs, logs = _start(tmp_path, scenario_file("kill", extra="duration_s: 60\n"),
                                   domain_id, realtime=True)
    try:
        assert _wait_for(lambda: "graph connected" in logs["plant_sim"].read_text(), 60)
        time.sleep(2.5)
        procs["recorder"].send_signal(signal.SIGKILL)
        procs["plant_sim"].send_signal(signal.SIGINT)  # stop sampling right after the kill
        procs["recorder"].wait(10)
    finally:
        graph.stop_processes(list(procs.values()))
    sampled = json.loads((tmp_path / "stats.json").read_text())["ticks"]
    assert not (bag / "metadata.yaml").exists()
    r = millctl("recover", str(bag), "--json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    run = read_run(bag)
    n = len(run.stamps_ns)
    # at most the last second (1000 ticks at 1 kHz) is lost, counting against every tick
    # the plant sampled, including the few after the kill
    assert sampled - 1000 <= n <= sampled
    assert (run.stamps_ns == 1_000_000_000 + 1_000_000 * np.arange(n)).all()
    again = millctl("recover", str(bag), cwd=tmp_path)
    assert again.returncode == 2 and "nothing to recover" in again.stderr


def test_excitation_experiment_through_the_graph_equals_offline(tmp_path, domain_id):
    exp = tmp_path / "exc.yaml"
    exp.write_text("rate_hz: 1000\npath: {type: hold}\nduration_s: 1.5\ncontroller:\n"
                   "  type: excitation\n  axis: y\n  signal: {kind: identification, "
                   "f_min_hz: 1, f_max_hz: 40, lines: 6, repetitions: 2}\n")
    for mode in ("offline", "graph"):
        r = millctl("run", str(exp), "--mode", mode, "--out", str(tmp_path / mode),
                    "--no-plots", "--domain-id", str(domain_id), cwd=tmp_path)
        assert r.returncode == 0, r.stderr
    assert compare_bags(tmp_path / "offline", tmp_path / "graph", contract_topics(False)) == []
    run = read_run(tmp_path / "graph")
    assert np.std(run.measured[:, 1]) > 1e-5  # the excited axis moves
    assert np.all(run.measured[:, 0] == 0.0)  # the others hold
