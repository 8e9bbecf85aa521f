"""axis_driver on the `udp` backend, through the DAQ emulator process, in the node graph."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import pytest

from mill_bag.bagio import compare_bags, raw_messages, read_run
from mill_common import contract as c
from mill_graph import graph
from mill_graph.daq import start_emulator, stop_emulator
from mill_plant.udp_backend import query_status
from mill_sim.scenario import load_scenario

MILLCTL = str(graph.executable_path("mill_bringup", "millctl"))
TOPICS = [t.name for t in c.tick_topics(False)] + [c.SCENARIO.name]


def test_lockstep_bag_through_the_emulator_equals_plant_sims(tmp_path, scenario_file,
                                                              domain_id):
    scn = scenario_file("udp", extra="duration_s: 0.4\n"
                        "disturbance:\n  - {type: noise, rms_um: 1, bandwidth_hz: 40}\n")
    for name, extra in (("sim", []), ("udp", ["--plant", "axis_driver", "--backend", "udp"])):
        r = subprocess.run([MILLCTL, "run", str(scn), "--mode", "graph", "--out",
                            str(tmp_path / name), "--no-plots", "--domain-id", str(domain_id),
                            *extra], capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
    assert compare_bags(tmp_path / "sim", tmp_path / "udp", TOPICS) == []
    assert len(read_run(tmp_path / "udp").stamps_ns) == 400


@pytest.mark.parametrize("how", ["kill", "loss"])
def test_lost_daq_trips_the_driver_within_its_watchdog_and_leaves_it_safe(
        tmp_path, scenario_file, domain_id, how):
    scn = load_scenario(str(scenario_file("udpfault", extra="safety: {lockstep_timeout_s: 2}\n")))
    stats = tmp_path / "stats.json"
    nodes = graph.plan(scn, tmp_path / "bag", plant="axis_driver", stats_file=stats,
                       backend="udp")
    machine = next(n for n in nodes if n.package == "mill_plant")
    emulator, address = start_emulator(machine.params, tmp_path)
    if how == "loss":  # test only: the driver drops 60 % of its datagrams, 2 tries each
        machine.params.update(udp_loss_rate=0.6, udp_attempts=2, udp_timeout_s=0.02)
    machine.params["address"] = address
    procs, logs = graph.start_processes(nodes, tmp_path, domain_id)
    try:
        end = time.monotonic() + 60
        log = logs[machine.name]
        while "graph connected" not in log.read_text(errors="replace"):
            assert time.monotonic() < end and procs[machine.name].poll() is None, \
                log.read_text()
            time.sleep(0.05)
        t0 = time.monotonic()
        if how == "kill":
            time.sleep(0.2)
            t0 = time.monotonic()
            emulator.kill()
        while "FAULT BACKEND" not in log.read_text(errors="replace"):
            assert time.monotonic() - t0 < 2.0 + 1.0, log.read_text()  # the watchdog, + slack
            time.sleep(0.02)
        tripped_s = time.monotonic() - t0
        # the recorder gets the fault over DDS a little later (about 0.1 s under load):
        # stopping the graph before would close the bag without it (millctl waits for the
        # recorder's line too: graph.run_processes)
        while "fault recorded: BACKEND" not in logs["recorder"].read_text(errors="replace"):
            assert time.monotonic() - t0 < 30, logs["recorder"].read_text()
            time.sleep(0.02)
    finally:
        graph.stop_processes(list(procs.values()))
        stop_emulator(emulator)
    fig = json.loads(stats.read_text())
    assert "BACKEND" in fig["faults"]
    assert fig["safe_state"]["amplifiers_enabled"] is False
    assert fig["safe_state"]["brake_engaged"] is True
    # the bag holds the fault (it may hold no tick at all: the loss can strike at tick 0)
    faults = raw_messages(tmp_path / "bag").get(c.FAULT.name, [])
    assert any(b"BACKEND" in bytes(data) for _, data in faults), faults
    print(f"{how}: BACKEND fault {tripped_s:.3f} s after the loss")


DRIVER = """
import sys, time
from mill_plant.udp_backend import UdpBackend
b = UdpBackend(sys.argv[1], heartbeat_timeout_s=5.0)
b.open(); b.enable_amplifiers(); b.release_brake()
print("active", flush=True)
time.sleep(60)
"""


def test_the_emulator_watches_the_drivers_heartbeat_with_the_drivers_timeout(tmp_path,
                                                                            scenario_file):
    """The emulator millctl starts takes its heartbeat timeout from the driver's parameters
    (2 s here; default 1 s): the driver stopped for 1.3 s keeps the session (the default
    timeout would drop it); killed, it loses the session after the 2 s."""
    scn = load_scenario(str(scenario_file("udphb", extra="duration_s: 0.1\n")))
    nodes = graph.plan(scn, tmp_path / "bag", plant="axis_driver", backend="udp")
    machine = next(n for n in nodes if n.package == "mill_plant")
    emulator, address = start_emulator({**machine.params, "heartbeat_timeout_s": 2.0}, tmp_path)
    driver = subprocess.Popen([sys.executable, "-c", DRIVER, address], stdout=subprocess.PIPE,
                              text=True)
    try:
        assert driver.stdout is not None and driver.stdout.readline().strip() == "active"
        driver.send_signal(signal.SIGSTOP)
        time.sleep(1.3)
        driver.send_signal(signal.SIGCONT)
        time.sleep(0.1)
        state, age = query_status(address)
        assert state.amplifiers_enabled and not state.brake_engaged and 0 <= age < 2.0
        driver.kill()
        driver.wait()
        t0 = time.monotonic()
        while query_status(address)[0].amplifiers_enabled and time.monotonic() - t0 < 6.0:
            time.sleep(0.01)
        elapsed = time.monotonic() - t0
        state, age = query_status(address)
        assert not state.amplifiers_enabled and state.brake_engaged and age == -1.0
        assert 1.4 < elapsed < 2.0 + 0.5, elapsed  # the driver's timeout, not the default's
    finally:
        if driver.poll() is None:
            driver.kill()
        stop_emulator(emulator)
    log = (tmp_path / "daq_emulator.log").read_text()
    assert "driver heartbeat lost (" in log and "> 2 s)" in log
    gap = float(log.split("longest driver heartbeat gap ")[1].split()[0])
    assert 1.3 <= gap < 2.0  # the stop, and the emulator says so
