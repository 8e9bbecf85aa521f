"""The manager's machine side through a backend (`--mode manager --plant axis_driver
--backend sim|udp`), and `--address`: a DAQ already running, driven in every mode that takes
`--plant`, instead of an emulator started for the run."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

from mill_bag.bagio import compare_bags, raw_messages, read_run
from mill_common import contract as c
from mill_graph import graph
from mill_plant.disturbance import DisturbanceTable, parse_disturbance_text
from mill_plant.udp_backend import UdpBackend

MILLCTL = str(graph.executable_path("mill_bringup", "millctl"))
TOPICS = [t.name for t in c.tick_topics(False)] + [c.SCENARIO.name]
NOISE = "[{type: noise, rms_um: 1, bandwidth_hz: 40}]"
EXTRA = f"duration_s: 0.3\ndisturbance: {NOISE}\n"  # 300 ticks; the scenarios' seed is 3


def millctl(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([MILLCTL, *args], cwd=cwd, capture_output=True, text=True,
                          timeout=300)


def offline_bag(scn: Path, out: Path) -> Path:
    r = millctl("run", str(scn), "--mode", "offline", "--out", str(out), "--no-plots",
                cwd=out.parent)
    assert r.returncode == 0, r.stderr
    return out


@pytest.mark.parametrize("backend", ["sim", "udp"])
def test_lockstep_manager_through_the_drivers_backend_gives_plant_sims_bag(
        tmp_path, scenario_file, domain_id, backend):
    """Lockstep, the manager over the `sim` backend, or over `udp` through the DAQ emulator
    started for the run: byte-identical contract topics to plant_sim's bag (the offline bag,
    which equals the graph's: test_graph, test_udp_graph), the machine left safe."""
    scn = scenario_file("mgrdrv", extra=EXTRA)
    off = offline_bag(scn, tmp_path / "off")
    r = millctl("run", str(scn), "--mode", "manager", "--plant", "axis_driver", "--backend",
                backend, "--out", str(tmp_path / "on"), "--no-plots", "--json", "--domain-id",
                str(domain_id), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert compare_bags(off, tmp_path / "on", TOPICS) == []
    plant = json.loads(r.stdout)["plant"]
    assert plant["ticks"] == 300 and plant["backend"] == backend and plant["faults"] == []
    safe = plant["safe_state"]
    assert (safe["amplifiers_enabled"], safe["brake_engaged"]) == (False, True)
    if backend == "udp":
        assert plant["daq"] == "DAQ emulator started for the run"
        assert plant["link"]["exchanges"] >= 2 * 300 and plant["link"]["retries"] == 0


def test_address_drives_a_hand_started_emulator_in_the_manager_and_the_composed_graph(
        tmp_path, scenario_file, domain_id, daq):
    """`--address` to an emulator started by hand (the scenario's model, noise and seed):
    the manager's bag equals plant_sim's; a second run, composed, drives the same machine on
    (its disturbance is the machine's ticks 300..599: its time went on), and the DAQ keeps
    running after both, started by neither."""
    scn = scenario_file("addr", extra=EXTRA)
    off = offline_bag(scn, tmp_path / "off")
    proc, addr = daq("--model", "machine_default", "--seed", "3", "--disturbance", NOISE)
    r = millctl("run", str(scn), "--mode", "manager", "--plant", "axis_driver", "--backend",
                "udp", "--address", addr, "--out", str(tmp_path / "mgr"), "--no-plots",
                "--json", "--domain-id", str(domain_id), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert compare_bags(off, tmp_path / "mgr", TOPICS) == []
    plant = json.loads(r.stdout)["plant"]
    assert plant["daq"] == f"DAQ at {addr}" and plant["link"]["address"] == addr
    r = millctl("run", str(scn), "--mode", "composed", "--plant", "axis_driver", "--backend",
                "udp", "--address", addr, "--out", str(tmp_path / "comp"), "--no-plots",
                "--domain-id", str(domain_id), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    dist = read_run(tmp_path / "comp").disturbance
    table = DisturbanceTable(parse_disturbance_text(NOISE), 1000.0, None, 3)
    assert dist is not None and (dist == table.values(300, 600)).all()
    assert proc.poll() is None
    log = (tmp_path / "daq0.log").read_text()
    assert log.count("session opened") == 2 and log.count("session closed by the driver") == 2


@pytest.mark.parametrize("mode,args,msg", [
    ("manager", ["--backend", "udp", "--address", "127.0.0.1"],
     "--address: bad UDP address '127.0.0.1' (expected host:port)"),
    ("graph", ["--backend", "udp", "--address", "127.0.0.1:0"],
     "--address: '127.0.0.1:0' needs a port"),
    ("composed", ["--address", "127.0.0.1:47800"],
     "--address needs --plant axis_driver --backend udp"),
    ("manager", ["--backend", "udp", "--address", "127.0.0.1:9"],
     "--address 127.0.0.1:9: no DAQ answers there ("),
])
def test_a_bad_address_is_one_error_line(tmp_path, scenario_file, mode, args, msg):
    r = millctl("run", str(scenario_file()), "--mode", mode, "--plant", "axis_driver", *args,
                "--out", str(tmp_path / "x"), cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip().splitlines() == [r.stderr.strip()], r.stderr
    assert r.stderr.startswith(f"millctl: error: {msg}"), r.stderr
    assert r.stdout == "" and not (tmp_path / "x").exists()


def test_a_daq_held_by_another_driver_is_refused_in_one_line(tmp_path, scenario_file, daq):
    _, addr = daq()
    other = UdpBackend(addr)
    other.open()
    try:
        r = millctl("run", str(scenario_file()), "--mode", "manager", "--plant", "axis_driver",
                    "--backend", "udp", "--address", addr, "--out", str(tmp_path / "x"),
                    cwd=tmp_path)
    finally:
        other.close()
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip().splitlines() == [r.stderr.strip()], r.stderr
    assert r.stderr.startswith(f"millctl: error: --address {addr}: the DAQ's session is held "
                               "by another driver (its last heartbeat "), r.stderr
    assert not (tmp_path / "x").exists()


def test_real_time_manager_through_udp_reports_misses_exchange_latency_and_worst_gap(
        tmp_path, scenario_file, domain_id):
    """At 1 kHz through the DAQ emulator: every tick recorded, and summary.json and the
    table give the deadline misses, the command latency, the worst gap between two ticks'
    commands and the DAQ exchange's round trip (measured, not judged: a loaded 2-core
    machine)."""
    r = millctl("run", str(scenario_file("rtudp", extra=EXTRA)), "--mode", "manager",
                "--realtime", "--plant", "axis_driver", "--backend", "udp", "--out",
                str(tmp_path / "rt"), "--no-plots", "--domain-id", str(domain_id), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    plant = json.loads((tmp_path / "rt" / "summary.json").read_text())["plant"]
    assert plant["ticks"] == 300
    assert all(0 <= plant["deadline_misses"][a] <= 300 for a in c.AXES)
    link = plant["link"]
    assert 0 < link["exchange_p50_s"] <= link["exchange_p99_s"] <= link["exchange_max_s"]
    assert link["exchanges"] >= 600
    assert 0 < plant["latency_p50_s"] <= plant["latency_p99_s"]
    assert plant["worst_gap_s"] >= 0.5e-3  # the ticks are 1 ms apart at best
    rt = next(ln for ln in r.stdout.splitlines() if " rt " in ln)
    assert "deadline misses " in rt and "of 300 ticks" in rt and "worst gap " in rt
    assert "DAQ exchange p50 " in rt
    counts = {t: len(m) for t, m in raw_messages(tmp_path / "rt").items()}
    assert all(counts[t.name] == 300 for t in c.tick_topics(False))


def test_a_cutting_load_through_the_emulator_is_refused_in_one_line(tmp_path, scenario_file):
    """A cutting load is computed from the run's path, which the DAQ emulator does not know."""
    scn = scenario_file("cut", extra="disturbance: [{type: cutting, spindle_rpm: 35000}]\n")
    r = millctl("run", str(scn), "--mode", "manager", "--plant", "axis_driver", "--backend",
                "udp", "--out", str(tmp_path / "x"), cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip().splitlines() == [r.stderr.strip()], r.stderr
    assert r.stderr.startswith("millctl: error: a cutting load is computed from the run's "
                               "path, which the DAQ emulator does not know"), r.stderr
    assert not (tmp_path / "x").exists()
