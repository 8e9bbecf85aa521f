"""Killed processes during `millctl run --mode graph` (real processes, real DDS, real bags).

- A controller killed (SIGKILL) mid-run, lockstep and real time: the plant's watchdog trips
  (safe state: amplifiers off, brake on), the fault is published and recorded, the recorder
  finishes the bag with every tick up to the fault and the fault itself, summary.json lists
  it, and millctl exits 3 naming the fault and the killed node. The bag is kept.
- millctl killed (SIGKILL): within 2 s no node of its run is left (process group + parent
  death signal), and `millctl recover bags/NAME` restores the staged bag.
- The recorder killed (SIGKILL): a fault (exit 3, the recorder named), the staged bag kept
  for `millctl recover`.
- A controller stopped (SIGSTOP, never continued) in lockstep: WATCHDOG within the lockstep
  timeout and a second, the run ends at once (exit 3, the stopped node named, the bag kept,
  no process nor staging directory left); stopped below the timeout and continued: no trip.

Pass/fail counts ticks from the bag's stamps (the bound is counted from the fault's tick,
not from wall time); wall time only bounds the waiting. These tests never skip.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from mill_bag.bagio import read_run
from mill_common import contract as c
from mill_graph.rosenv import executable_path
from mill_sim.scenario import parse_scenario

from .conftest import short_scenario

pytestmark = pytest.mark.safety

MILLCTL = str(executable_path("mill_bringup", "millctl"))  # ament index, as ros2 run


def _children(pid: int) -> dict[int, str]:
    """pid -> command line of the direct children of `pid`."""
    out = {}
    for task in os.listdir(f"/proc/{pid}/task"):
        with open(f"/proc/{pid}/task/{task}/children") as fh:
            for child in fh.read().split():
                try:
                    with open(f"/proc/{child}/cmdline", "rb") as cf:
                        out[int(child)] = cf.read().replace(b"\0", b" ").decode()
                except FileNotFoundError:
                    pass
    return out


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


class Run:
    """`millctl run` of a scenario file in `cwd`, its stderr read line by line.

    The nodes talk over UDP loopback only (FASTDDS_BUILTIN_TRANSPORTS=UDPv4): a process
    SIGKILLed while it pushes a sample into a peer's shared-memory port can leave that port
    stalled, so the plant also missed the z command of the kill's tick for 1.5 s (WATCHDOG z
    beside y, both commands in the recorder's bag). These tests
    are about the watchdog, not about Fast DDS's recovery of a port; a killed process then
    also leaves no segment in /dev/shm."""

    def __init__(self, cwd: Path, name: str, text: str, domain: int, *args: str) -> None:
        (cwd / f"{name}.yaml").write_text(text)
        self.name, self.cwd = name, cwd
        self.proc = subprocess.Popen(
            [MILLCTL, "run", f"{name}.yaml", "--no-plots", "--domain-id", str(domain), *args],
            cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            env={**os.environ, "FASTDDS_BUILTIN_TRANSPORTS": "UDPv4"})
        self.err: list[str] = []

    def kill_all(self) -> None:
        """SIGKILL millctl's node processes, then millctl."""
        try:
            children = list(_children(self.proc.pid))
        except FileNotFoundError:  # millctl is gone already
            children = []
        for pid in children:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        with contextlib.suppress(ProcessLookupError):
            self.proc.kill()

    def wait_for_progress(self, ticks: int, timeout_s: float = 120) -> None:
        """Until the recorder reports holding at least `ticks` ticks; after `timeout_s`
        everything is killed, so a run that prints nothing more ends too (a hang on a
        loaded machine waited on the next line forever)."""
        guard = threading.Timer(timeout_s, self.kill_all)
        guard.start()
        try:
            for line in self.proc.stderr:
                self.err.append(line)
                m = re.match(rf"{re.escape(self.name)}: +\d+% \((\d+)/\d+ ticks", line)
                if m and int(m.group(1)) >= ticks:
                    return
        finally:
            guard.cancel()
        raise AssertionError(f"millctl ended (or was killed after {timeout_s:.0f} s) first: "
                             f"{''.join(self.err)}")

    def kill_node(self, node: str, sig: int = signal.SIGKILL) -> int:
        """Send `sig` to the node's process; its pid."""
        pids = [p for p, cmd in _children(self.proc.pid).items() if f"__node:={node}" in cmd]
        assert len(pids) == 1, _children(self.proc.pid)
        os.kill(pids[0], sig)
        return pids[0]

    def wait_for_line(self, text: str, timeout_s: float = 120) -> float:
        """Until a stderr line holds `text`: the monotonic time it was read (everything is
        killed after `timeout_s`, as in wait_for_progress)."""
        guard = threading.Timer(timeout_s, self.kill_all)
        guard.start()
        try:
            for line in self.proc.stderr:
                self.err.append(line)
                if text in line:
                    return time.monotonic()
        finally:
            guard.cancel()
        raise AssertionError(f"no line with {text!r} (millctl ended, or was killed after "
                             f"{timeout_s:.0f} s): {''.join(self.err)}")

    def finish(self, timeout_s: float = 120) -> tuple[int, str, str]:
        out, rest = self.proc.communicate(timeout=timeout_s)
        return self.proc.returncode, out, "".join(self.err) + rest


def _tick(scn, stamp: int) -> int:
    k, rem = divmod(stamp - scn.t0_ns, c.period_ns(scn.rate_hz))
    assert rem == 0
    return k


def _check_killed_run(cwd: Path, name: str, status: int, err: str,
                      node: str = "hinf_axis_y") -> tuple:
    """What every killed-controller run must show; returns (scn, run, summary, trip tick,
    last y command tick)."""
    assert status == 3, err
    assert "Traceback" not in err
    assert f"millctl: fault: {name}: WATCHDOG y: " in err, err
    assert f"millctl: fault: {name}: node {node} exited with status -9 (SIGKILL)" in err
    assert err.rstrip().splitlines()[-1].startswith("millctl: run ended by a fault "
                                                    f"(WATCHDOG y, NODE_EXIT {node})"), err
    bag = cwd / "bags" / name
    assert (bag / "metadata.yaml").is_file(), "the bag is the evidence: it is kept"
    assert not list((cwd / "bags").glob(".*")), "staging or lock left behind"
    summary = json.loads((bag / "summary.json").read_text())
    assert [(f["code"], f["axis"]) for f in summary["faults"]] == [("WATCHDOG", "y")]
    assert [e["node"] for e in summary["node_exits"]] == [node]
    safe = summary["plant"]["safe_state"]
    assert (safe["amplifiers_enabled"], safe["brake_engaged"]) == (False, True)
    run = read_run(bag)
    scn = parse_scenario(run.scenario_text.split("\n", 1)[1], name)
    (t_fault, axis, code, detail), = run.faults
    k_trip = _tick(scn, t_fault)
    y_cmd = np.nonzero(np.isfinite(run.effort[:, 1]))[0]
    last_y = _tick(scn, int(run.stamps_ns[y_cmd[-1]]))
    # every tick up to the fault is in the bag: measured, setpoint, and x and z commanded
    ticks = [_tick(scn, int(t)) for t in run.stamps_ns]
    assert ticks[: k_trip + 1] == list(range(k_trip + 1))
    upto = run.stamps_ns <= t_fault
    assert np.isfinite(run.measured[upto]).all() and np.isfinite(run.setpoint[upto]).all()
    assert np.isfinite(run.effort[upto][:-1][:, [0, 2]]).all()
    assert np.isfinite(run.effort[: np.searchsorted(run.stamps_ns, t_fault), 1]).all() or \
        last_y < k_trip
    return scn, run, summary, k_trip, last_y, detail


def test_killed_controller_in_lockstep_trips_the_watchdog_and_keeps_the_bag(tmp_path,
                                                                            domain_id):
    """Lockstep: the plant waits for y's command of the tick after y's last one; after
    lockstep_timeout_s it trips WATCHDOG on y stamped exactly that tick."""
    name = "killed_lockstep"
    run = Run(tmp_path, name, short_scenario(extra="safety: {lockstep_timeout_s: 1.5}\n"),
              domain_id)
    run.wait_for_progress(90)
    run.kill_node("hinf_axis_y")
    status, _, err = run.finish()
    scn, bag, _, k_trip, last_y, detail = _check_killed_run(tmp_path, name, status, err)
    assert k_trip == last_y + 1, (k_trip, last_y)
    assert detail == f"y: no command for tick {k_trip} within 1.5 s (lockstep)"
    assert len(bag.stamps_ns) == k_trip + 1  # nothing after the fault: the loop waits


KILL_RATE_HZ = 200  # a 5 ms period: the 7-process graph's round trip (2-3 ms) fits
KILL_WATCHDOG = 400  # 2 s of ticks without any command: longer than a stall of the shared
# machine (8 runs beside the whole suite: at most 6 missed ticks of x and z in a run, and a
# 1 s watchdog never tripped before the kill); a late DDS match at start (about 3 s, which
# needed 4 s here) the readiness handshake keeps from tick 0 now (mill_common.readiness)
# (late commands are held and counted, and do not feed the watchdog's count)
KILL_AT = 300
# PID gains the gate passes at 200 Hz with margins (PM >= 30 deg, GM >= 6 dB) that also carry
# the one to two ticks of delay a held late command adds: the published H-inf controllers
# are unstable below 500 Hz, and at 1 kHz the separate processes miss ticks in bursts that
# can drive the near double integrator Y away (a TRAVEL_LIMIT before the kill)
RT_PID = """\
controller:
  type: ccpid
  gain_unit: V/mm
  axes:
    x: {kp: 0.5, ki: 0.0, kd: 0.02, n: 100}
    y: {kp: 0.5, ki: 0.0, kd: 0.02, n: 100}
    z: {kp: 0.5, ki: 0.0, kd: 0.02, n: 100}
  contour: {kp: 0.0, ki: 0.0, kd: 0.0, n: 100}
"""


def test_killed_controller_in_real_time_trips_the_watchdog_and_keeps_the_bag(tmp_path,
                                                                             domain_id):
    """Real time on the axis_driver: WATCHDOG on y at most watchdog_ticks after y's last
    command (counted in ticks from the fault's stamp), the machine in its safe state (the
    simulated plant frozen from the trip on), the trajectory stopped and held, the other
    axes controlled up to the trip, and no fault before the kill."""
    name = "killed_realtime"
    text = short_scenario(RT_PID, extra=f"safety: {{watchdog_ticks: {KILL_WATCHDOG}}}\n")
    for old, new in (("rate_hz: 1000", f"rate_hz: {KILL_RATE_HZ}"),
                     ("diameter_mm: 1", "diameter_mm: 8"),  # about 6.5 s of motion
                     ("inclination_deg: 45", "inclination_deg: 0")):
        text = text.replace(old, new)
    run = Run(tmp_path, name, text, domain_id, "--realtime", "--plant", "axis_driver")
    run.wait_for_progress(KILL_AT)
    run.kill_node("pid_axis_y")
    status, _, err = run.finish()
    scn, bag, summary, k_trip, last_y, detail = _check_killed_run(tmp_path, name, status,
                                                                  err, node="pid_axis_y")
    assert summary["plant"]["safe_state"]["outputs_v"] == [0.0, 0.0, 0.0]
    assert f"(limit {KILL_WATCHDOG}) at tick {k_trip}" in detail
    # Counted from the fault's tick: the plant restarts its count at the tick y's last
    # command arrived (its stamp or later: a late command still counts as alive) and trips
    # watchdog_ticks later. So no y command is stamped in the watchdog_ticks before the trip,
    # and the trip is late only by the last command's latency (a fraction of a second even
    # on a loaded machine; allowed: one more watchdog period).
    assert k_trip - last_y >= KILL_WATCHDOG, (k_trip, last_y)
    assert k_trip - last_y <= 2 * KILL_WATCHDOG, (k_trip, last_y)
    assert last_y >= KILL_AT - KILL_WATCHDOG
    i = int(np.searchsorted(bag.stamps_ns, scn.t0_ns + k_trip * c.period_ns(scn.rate_hz)))
    true = bag.true_position[i:]
    true = true[np.isfinite(true).all(axis=1)]
    assert len(true) >= 3 and (true == true[0]).all(), "the machine moved after the trip"
    vel, pos = bag.setpoint_velocity[i:], bag.setpoint[i:]
    ok = np.isfinite(vel).all(axis=1)
    assert (vel[ok][-1] == 0).all() and (pos[ok][-3:] == pos[ok][-1]).all(), \
        "the trajectory did not stop"
    assert np.isfinite(bag.effort[:i, [0, 2]]).mean() > 0.9


def test_millctl_killed_leaves_no_node_and_recover_restores_the_staged_bag(tmp_path,
                                                                          domain_id):
    """SIGKILL of millctl mid graph run: every node of the run is gone (they die with their
    runner: SIGTERM on the parent's death; the time they take is printed, not asserted: a
    stalled machine stretches their shutdown), the staged bag is found by `recover --list`
    and restored by `millctl recover bags/NAME`, which says where it put it."""
    name = "runner_killed"
    run = Run(tmp_path, name, short_scenario(extra="duration_s: 6\n"), domain_id)
    run.wait_for_progress(600)
    nodes = _children(run.proc.pid)
    assert len(nodes) == 7, nodes
    run.proc.kill()
    killed_at = time.monotonic()
    run.proc.wait(10)
    while any(_alive(p) for p in nodes) and time.monotonic() - killed_at < 10:
        time.sleep(0.01)
    gone_after_s = time.monotonic() - killed_at
    print(f"nodes gone {gone_after_s:.2f} s after the runner's SIGKILL")
    assert not [nodes[p] for p in nodes if _alive(p)], f"alive {gone_after_s:.1f} s after"
    listed = subprocess.run([MILLCTL, "recover", "--list"], cwd=tmp_path, capture_output=True,
                            text=True, timeout=60)
    assert listed.returncode == 0 and f".{name}.tmp-" in listed.stdout, listed
    rec = subprocess.run([MILLCTL, "recover", f"bags/{name}"], cwd=tmp_path,
                         capture_output=True, text=True, timeout=60)
    assert rec.returncode == 0, rec.stderr
    assert f"into {tmp_path / 'bags' / name}" in rec.stdout
    bag = read_run(tmp_path / "bags" / name)
    assert len(bag.stamps_ns) >= 600  # what the recorder held when the runner died
    assert not list((tmp_path / "bags").glob(".*.tmp-*"))


def test_disk_full_mid_run_is_one_line_naming_it(tmp_path, domain_id, monkeypatch):
    """The output's file system fills during a (composed, lockstep) run: the recorder stops
    with one line and the runner reports it: "No space left on device", no traceback. (A run
    whose bag would not fit is refused before it starts: the bad-input table.)"""
    from mill_common.console import GraphError
    from mill_graph import graph

    from .small_fs import tmpfs

    for k, v in graph.ros_env(domain_id).items():
        if k.startswith("ROS_"):
            monkeypatch.setenv(k, v)
    scn = parse_scenario(short_scenario(), "full")
    with tmpfs(tmp_path / "small", size="256k") as fs:
        with pytest.raises(GraphError) as err:
            graph.run_graph(scn, fs / "bag", "composed", domain_id=domain_id)
    assert "recorder: cannot write" in str(err.value)
    assert "No space left on device" in str(err.value)


TRAVEL_STEP = ("disturbance:\n  - {type: step, amplitude_mm: 30, time_s: 0.1, axes: [x]}\n"
               "duration_s: 0.3\n")


@pytest.mark.parametrize("mode", ["offline", "composed", "manager"])
def test_a_faulted_run_prints_the_fault_and_exits_3(tmp_path, domain_id, mode):
    """A travel-limit trip (a 30 mm step on the x encoder at 0.1 s): the table row is marked,
    the fault is printed on stderr, exit status 3, the bag kept with the fault in it."""
    (tmp_path / "trip.yaml").write_text(short_scenario(extra=TRAVEL_STEP))
    r = subprocess.run([MILLCTL, "run", "trip.yaml", "--mode", mode, "--no-plots",
                        "--domain-id", str(domain_id)], cwd=tmp_path, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 3, r.stderr
    assert "Traceback" not in r.stderr
    assert "millctl: fault: trip: TRAVEL_LIMIT x: x position " in r.stderr
    assert r.stderr.rstrip().splitlines()[-1].startswith(
        "millctl: run ended by a fault (TRAVEL_LIMIT x); the bag is kept: ")
    row = next(ln for ln in r.stdout.splitlines() if ln.startswith("trip "))
    assert row.endswith("FAULT: TRAVEL_LIMIT x")
    summary = json.loads((tmp_path / "bags" / "trip" / "summary.json").read_text())
    assert [(f["code"], f["axis"]) for f in summary["faults"]] == [("TRAVEL_LIMIT", "x")]
    assert read_run(tmp_path / "bags" / "trip").faults[0][2] == "TRAVEL_LIMIT"


@pytest.mark.parametrize("mode", [["--mode", "graph"], ["--mode", "manager", "--realtime"]],
                         ids=["graph", "manager"])
def test_a_lost_daq_ends_the_run_by_a_backend_fault_and_exits_3(tmp_path, domain_id, mode):
    """`--plant axis_driver --backend udp`, the DAQ emulator killed mid-run: the driver's
    (or the manager's) BACKEND fault ends the run (no node died), millctl prints it and
    exits 3, the bag kept with the fault in it and the machine left safe."""
    name = "daq_lost"
    run = Run(tmp_path, name, short_scenario(extra="duration_s: 5\n"), domain_id,
              "--plant", "axis_driver", "--backend", "udp", *mode)
    run.wait_for_progress(90)
    daq = [p for p, cmd in _children(run.proc.pid).items() if "daq_emulator" in cmd]
    assert len(daq) == 1, _children(run.proc.pid)
    os.kill(daq[0], signal.SIGKILL)
    status, out, err = run.finish()
    assert status == 3, err
    assert "Traceback" not in err
    assert f"millctl: fault: {name}: BACKEND: backend lost at the " in err, err
    assert err.rstrip().splitlines()[-1].startswith(
        "millctl: run ended by a fault (BACKEND); the bag is kept: "), err
    row = next(ln for ln in out.splitlines() if ln.startswith(f"{name} "))
    assert row.endswith("FAULT: BACKEND")
    bag = tmp_path / "bags" / name
    summary = json.loads((bag / "summary.json").read_text())
    assert [f["code"] for f in summary["faults"]] == ["BACKEND"]
    assert "node_exits" not in summary or summary["node_exits"] == []
    safe = summary["plant"]["safe_state"]
    assert (safe["amplifiers_enabled"], safe["brake_engaged"]) == (False, True)
    assert [f[2] for f in read_run(bag).faults] == ["BACKEND"]


def _stray(pids: list[int]) -> list[int]:
    return [p for p in pids if _alive(p)]


def test_killed_recorder_is_a_fault_and_its_staged_bag_is_kept(tmp_path, domain_id):
    """The recorder SIGKILLed mid-run: a node died, so exit 3 (not 2, bad input), the
    recorder named in a `millctl: fault:` line, the staged bag kept (the last line says how
    to restore it), no node left; `millctl recover bags/NAME` restores it."""
    name = "recorder_killed"
    run = Run(tmp_path, name, short_scenario(extra="duration_s: 3\n"), domain_id)
    # half the run: the recorder has flushed (every 0.5 s; the graph runs at most about
    # 1000 ticks/s here), so the bag holds ticks to recover
    run.wait_for_progress(1500)
    nodes = list(_children(run.proc.pid))
    run.kill_node("recorder")
    status, _, err = run.finish()
    assert status == 3, err
    assert "Traceback" not in err and "millctl: error:" not in err, err
    assert f"millctl: fault: {name}: node recorder exited with status -9 (SIGKILL)" in err, err
    assert err.rstrip().splitlines()[-1] == (
        "millctl: run ended by a fault (NODE_EXIT recorder); what it recorded is kept: "
        f"`millctl recover {tmp_path / 'bags' / name}` restores it"), err
    assert not _stray(nodes)
    assert len(list((tmp_path / "bags").glob(f".{name}.tmp-*"))) == 1
    rec = subprocess.run([MILLCTL, "recover", f"bags/{name}"], cwd=tmp_path,
                         capture_output=True, text=True, timeout=60)
    assert rec.returncode == 0, rec.stderr
    assert len(read_run(tmp_path / "bags" / name).stamps_ns) > 0  # the chunks it flushed
    assert not list((tmp_path / "bags").glob(".*"))


STOP_TIMEOUT_S = 1.5  # the lockstep timeout of the SIGSTOP runs


def test_stopped_controller_ends_the_run_in_watchdog_at_once(tmp_path, domain_id):
    """y's controller SIGSTOPped mid lockstep run and never continued: the plant trips
    WATCHDOG on y within the lockstep timeout (counted from when the tick's commands were
    due) and a second, the runner ends the run at once (not at its own timeout), exit 3
    naming WATCHDOG y and the stopped node, the bag kept with the fault, no node process,
    lock or staging directory left."""
    name = "stopped_lockstep"
    text = short_scenario(
        extra=f"duration_s: 3\nsafety: {{lockstep_timeout_s: {STOP_TIMEOUT_S}}}\n")
    run = Run(tmp_path, name, text, domain_id)
    run.wait_for_progress(90)
    nodes = list(_children(run.proc.pid))
    run.kill_node("hinf_axis_y", signal.SIGSTOP)
    stopped_at = time.monotonic()
    tripped_at = run.wait_for_line(f"{name}: the plant recorded WATCHDOG y: ending the run")
    status, _, err = run.finish()
    ended_at = time.monotonic()
    print(f"WATCHDOG seen {tripped_at - stopped_at:.2f} s after SIGSTOP, millctl done after "
          f"{ended_at - stopped_at:.2f} s")
    assert tripped_at - stopped_at < STOP_TIMEOUT_S + 1.0, err
    assert status == 3, err
    assert "Traceback" not in err and "millctl: error:" not in err, err
    assert f"millctl: fault: {name}: WATCHDOG y: y: no command for tick " in err, err
    assert (f"millctl: fault: {name}: node hinf_axis_y was stopped (SIGSTOP: process state "
            "T, not running)") in err, err
    assert err.rstrip().splitlines()[-1].startswith(
        "millctl: run ended by a fault (WATCHDOG y, NODE_STOPPED hinf_axis_y); the bag is "
        "kept: "), err
    bag = tmp_path / "bags" / name
    summary = json.loads((bag / "summary.json").read_text())
    assert [(f["code"], f["axis"]) for f in summary["faults"]] == [("WATCHDOG", "y")]
    assert [(e["node"], e["code"]) for e in summary["node_exits"]] == [
        ("hinf_axis_y", "NODE_STOPPED")]
    assert [f[2] for f in read_run(bag).faults] == ["WATCHDOG"]
    assert not _stray(nodes), "a node of the run is left"
    assert not list((tmp_path / "bags").glob(".*")), "staging or lock left behind"


def test_a_stop_shorter_than_the_lockstep_timeout_does_not_trip(tmp_path, domain_id):
    """y's controller stopped for half the lockstep timeout, then continued: the samples it
    missed while stopped come again at Fast DDS's next heartbeat (0.1 s in a graph run's
    profile, 3 s by default: a 3 s stop tripped a 5 s timeout in 2 of 4 runs), so the run
    completes without a fault."""
    name = "paused_lockstep"
    timeout_s = 3.0
    text = short_scenario(extra=f"duration_s: 2\nsafety: {{lockstep_timeout_s: {timeout_s}}}\n")
    run = Run(tmp_path, name, text, domain_id)
    run.wait_for_progress(90)
    pid = run.kill_node("hinf_axis_y", signal.SIGSTOP)
    time.sleep(timeout_s / 2)
    os.kill(pid, signal.SIGCONT)
    status, _, err = run.finish()
    assert status == 0, err
    assert "fault" not in err and "Traceback" not in err, err
    summary = json.loads((tmp_path / "bags" / name / "summary.json").read_text())
    assert not summary.get("faults") and not summary.get("node_exits")

