"""Controller-manager mode: one node steps the loop and publishes every contract topic; its
bag equals the offline bag (and so the graph's and the composed one's)."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest
import yaml

from mill_bag.bagio import compare_bags, raw_messages, read_run
from mill_common import contract as c
from mill_graph import graph

from .conftest import CCPID, HINF, short_scenario
from .test_killed import Run

MILLCTL = str(graph.executable_path("mill_bringup", "millctl"))


def millctl(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([MILLCTL, *args], cwd=cwd, capture_output=True, text=True,
                          timeout=300)


def offered_qos(bag: Path) -> dict[str, list]:
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    return {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"]
            for t in meta["topics_with_message_count"] if t["message_count"]}


@pytest.mark.parametrize("controller", [HINF, CCPID], ids=["hinf", "ccpid"])
def test_manager_bag_equals_offline_bag(tmp_path, scenario_file, domain_id, controller):
    scn = scenario_file("mgr", controller=controller,
                        extra="disturbance:\n  - {type: noise, rms_um: 1, bandwidth_hz: 40}\n")
    off = millctl("run", str(scn), "--mode", "offline", "--out", str(tmp_path / "off"),
                  "--no-plots", cwd=tmp_path)
    assert off.returncode == 0, off.stderr
    on = millctl("run", str(scn), "--mode", "manager", "--out", str(tmp_path / "on"),
                 "--no-plots", "--json", "--domain-id", str(domain_id), cwd=tmp_path)
    assert on.returncode == 0, on.stderr
    cross = controller is CCPID
    topics = [t.name for t in c.tick_topics(cross)] + [c.SCENARIO.name]
    assert compare_bags(tmp_path / "off", tmp_path / "on", topics) == []
    assert offered_qos(tmp_path / "off") == offered_qos(tmp_path / "on")
    summary = json.loads(on.stdout)
    assert summary["mode"] == "manager"
    assert summary["plant"]["ticks"] == summary["n_ticks"] > 800
    assert summary["plant"]["deadline_misses"] == {"x": 0, "y": 0, "z": 0}


def test_offline_refuses_another_plant(tmp_path, scenario_file):
    """The manager takes `--plant axis_driver` (test_manager_driver); the offline loop has
    no machine-side node to choose."""
    r = millctl("run", str(scenario_file()), "--mode", "offline", "--plant", "axis_driver",
                "--out", str(tmp_path / "x"), cwd=tmp_path)
    assert r.returncode == 2
    assert r.stderr.strip() == ("millctl: error: --realtime and --plant need --mode graph, "
                                "composed or manager")
    assert not (tmp_path / "x").exists()


def test_closed_loop_estop_stops_the_machine_and_the_setpoints(scenario_file):
    """The manager's e-stop input (ClosedLoop.estop, applied between ticks): one ESTOP fault
    stamped the last tick, 0 V and amplifiers off from then on, setpoints held at rest."""
    from mill_sim.closed_loop import ClosedLoop
    from mill_sim.scenario import load_scenario

    loop = ClosedLoop(load_scenario(str(scenario_file())))
    for _ in range(300):
        loop.step()
    assert loop.estop(True) == [(1_000_000_000 + 299 * 1_000_000, "", "ESTOP",
                                 "e-stop input active")]
    held = loop.step().setpoint
    ticks = [loop.step() for _ in range(5)]
    assert all(t.setpoint == held and t.setpoint[1] == (0.0, 0.0, 0.0) for t in ticks)
    assert loop.machine.outputs == (0.0, 0.0, 0.0)
    assert not loop.machine.backend.amplifiers_enabled
    assert loop.estop(True) == []  # latched: no second fault


def test_manager_real_time_says_how_it_was_scheduled(tmp_path, scenario_file, domain_id):
    """`--realtime`: every tick recorded by the manager itself (one process), and
    summary.json says what scheduling its loop thread got: SCHED_FIFO 50 where
    permitted (root here), else the refusal, never an error."""
    on = millctl("run", str(scenario_file("rt")), "--mode", "manager", "--realtime",
                 "--out", str(tmp_path / "rt"), "--no-plots", "--json", "--domain-id",
                 str(domain_id), cwd=tmp_path)
    assert on.returncode == 0, on.stderr
    plant = json.loads(on.stdout)["plant"]
    used = plant["scheduler"]
    assert used == "SCHED_FIFO 50" or used.startswith("SCHED_OTHER (SCHED_FIFO 50 refused: ")
    n = json.loads(on.stdout)["n_ticks"]
    assert plant["ticks"] == n
    counts = {t: len(m) for t, m in raw_messages(tmp_path / "rt").items()}
    assert all(counts[t.name] == n for t in c.tick_topics(False))


def test_manager_killed_mid_run_keeps_what_it_recorded(tmp_path, domain_id):
    """SIGKILL of the manager (it writes the bag in its own process): a fault (exit 3),
    millctl names it and keeps the staged bag; `millctl recover` restores every tick up to
    the last flush (at most 0.5 s of real time before the kill)."""
    run = Run(tmp_path, "mgr_killed", short_scenario(extra="duration_s: 4\n"), domain_id,
              "--mode", "manager", "--realtime")
    run.wait_for_progress(1600)
    run.kill_node("manager")
    status, _, err = run.finish()
    assert status == 3 and "Traceback" not in err, err  # a node died: a fault
    assert "node manager exited with status -9 (SIGKILL)" in err, err
    assert err.rstrip().splitlines()[-1].startswith(
        "millctl: run ended by a fault (NODE_EXIT manager); what it recorded is kept: "
        "`millctl recover "), err
    rec = millctl("recover", "bags/mgr_killed", cwd=tmp_path)
    assert rec.returncode == 0, rec.stderr
    bag = read_run(tmp_path / "bags" / "mgr_killed")
    assert len(bag.stamps_ns) >= 1600 - 500 - 10  # the last flush: 0.5 s of 1 kHz ticks


@pytest.fixture
def ros_domain(domain_id, monkeypatch) -> int:
    """`domain_id` for a run in this process (run_composed sets the ROS_* variables)."""
    for k, v in graph.ros_env(domain_id).items():
        if k.startswith("ROS_"):
            monkeypatch.setenv(k, v)
    return domain_id


def test_manager_estop_in_real_time_is_applied_and_recorded(tmp_path, ros_domain):
    """An e-stop pressed at tick 150 and released at tick 250 (std_msgs/Bool, latched, from
    a node in the manager's process), in real time: one ESTOP fault a few ticks after the
    press, the machine braked from then on, and both inputs in the bag the manager writes
    itself."""
    from mill_bag.bagio import read_run as read

    from .safety_nodes import EstopAt
    from .test_safety import faults_of, period, scenario

    scn = scenario("duration_s: 0.5\n")
    made: list[EstopAt] = []

    def make_estop() -> EstopAt:
        made.append(EstopAt(scn.t0_ns + 150 * period(scn), scn.t0_ns + 250 * period(scn)))
        return made[-1]

    bag = tmp_path / "bag"
    graph.run_composed(graph.plan_manager(scn, bag, realtime=True), timeout_s=120,
                       domain_id=ros_domain, extra=[make_estop])
    run = read(bag)
    assert made and made[0].sent == [True, False]
    assert len(run.stamps_ns) == scn.n_ticks
    (k, axis, code, _), = faults_of(run, scn)
    assert (axis, code) == ("", "ESTOP") and 149 <= k < 250
    assert (run.true_position[k + 2:] == run.true_position[k + 2]).all()  # braked
    assert [bytes(d)[4] for _, d in raw_messages(bag)[c.ESTOP.name]] == [1, 0]
