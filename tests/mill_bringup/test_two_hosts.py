"""Two hosts (README "Two hosts"): the machine side on one, controllers and recorder on the
other, joined only by DDS over a veth pair between two network namespaces.

The test creates the namespaces and the pair itself (198.18.0.1 and .2, /24, a multicast
route on the veth, nothing routed anywhere else), starts every node with `millctl node` as
the README's per-host commands do, and removes it all afterwards. Shared memory is off
(FASTDDS_BUILTIN_TRANSPORTS=UDPv4): both namespaces share this kernel's /dev/shm, and the
data must cross the veth pair, which the pair's byte counters confirm.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from mill_bag.bagio import compare_bags, read_run
from mill_common import contract as c
from mill_graph import graph

MILLCTL = str(graph.executable_path("mill_bringup", "millctl"))
MACHINE_SIDE = ("plant_sim", "trajectory")
ADDRESSES = ("198.18.0.1", "198.18.0.2")


def _ip(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=20)


class Hosts:
    """Two network namespaces joined by a veth pair; `names[i]`, `links[i]`."""

    def __init__(self) -> None:
        tag = f"{os.getpid() % 100000}"
        self.names = (f"mill2h-a{tag}", f"mill2h-b{tag}")
        self.links = (f"m2a{tag}", f"m2b{tag}")

    def create(self) -> None:
        first = _ip("netns", "add", self.names[0])
        if first.returncode != 0:
            pytest.skip(f"`ip netns add` refused: {first.stderr.strip()}")
        steps = [("netns", "add", self.names[1]),
                 ("link", "add", self.links[0], "type", "veth", "peer", "name", self.links[1])]
        for ns, link, addr in zip(self.names, self.links, ADDRESSES):
            steps += [("link", "set", link, "netns", ns),
                      ("-n", ns, "link", "set", "lo", "up"),
                      ("-n", ns, "addr", "add", f"{addr}/24", "dev", link),
                      ("-n", ns, "link", "set", link, "up", "multicast", "on"),
                      ("-n", ns, "route", "add", "224.0.0.0/4", "dev", link)]
        for s in steps:
            r = _ip(*s)
            assert r.returncode == 0, f"ip {' '.join(s)}: {r.stderr}"

    def remove(self) -> None:
        for ns in self.names:
            _ip("netns", "del", ns)

    def tx_bytes(self, i: int) -> int:
        r = _ip("-n", self.names[i], "-j", "-s", "link", "show", self.links[i])
        return int(json.loads(r.stdout)[0]["stats64"]["tx"]["bytes"])


@pytest.fixture
def hosts():
    h = Hosts()
    h.create()
    try:
        yield h
    finally:
        h.remove()


def _start_per_host(h: Hosts, commands: list[list[str]], domain_id: int,
                    workdir: Path) -> dict[str, subprocess.Popen]:
    """Each printed `millctl node PKG EXE --ros-args -r __node:=NAME --params-file P`, as
    printed, in its host."""
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain_id),
           "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "FASTDDS_BUILTIN_TRANSPORTS": "UDPv4",
           "PYTHONUNBUFFERED": "1"}
    env.pop("ROS_STATIC_PEERS", None)
    procs = {}
    for cmd in commands:
        name = cmd[6].removeprefix("__node:=")
        ns = h.names[0] if name in MACHINE_SIDE else h.names[1]
        with open(workdir / f"{name}.log", "wb") as log:
            procs[name] = subprocess.Popen(["ip", "netns", "exec", ns, *cmd],
                                           env=env, stdout=log, stderr=subprocess.STDOUT,
                                           stdin=subprocess.DEVNULL)
    return procs


def _run_two_hosts(h: Hosts, scenario: Path, workdir: Path, domain_id: int,
                   realtime: bool) -> tuple[Path, Path, float]:
    """`millctl params` writes the parameters and prints the node commands; run them."""
    workdir.mkdir()
    bag = workdir / "bag"
    res = subprocess.run([MILLCTL, "params", str(scenario), "--out", str(workdir / "p.yaml"),
                          "--bag", str(bag), *(["--realtime"] if realtime else [])],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    commands = [line.split() for line in res.stdout.splitlines()]
    assert len(commands) == 7 and all(cmd[1] == "node" and cmd[4:6] == ["--ros-args", "-r"]
                                      for cmd in commands)
    t0 = time.monotonic()
    procs = _start_per_host(h, commands, domain_id, workdir)
    try:
        rec = procs["recorder"]
        rec.wait(timeout=120)
    finally:
        graph.stop_processes(list(procs.values()))
    elapsed = time.monotonic() - t0
    logs = {n: (workdir / f"{n}.log").read_text(errors="replace") for n in procs}
    assert rec.returncode == 0, logs
    for name, p in procs.items():
        assert p.returncode in (0, -signal.SIGINT, 130), (name, logs[name])
    return bag, workdir / "bag_plant_stats.json", elapsed


def test_lockstep_bag_over_the_veth_pair_equals_the_offline_bag(hosts, scenario_file,
                                                                domain_id, tmp_path):
    scn = scenario_file("twohost", extra="duration_s: 0.5\n"
                        "disturbance:\n  - {type: noise, rms_um: 1, bandwidth_hz: 40}\n")
    off = subprocess.run([MILLCTL, "run", str(scn), "--mode", "offline", "--out",
                          str(tmp_path / "off"), "--no-plots"], capture_output=True, text=True)
    assert off.returncode == 0, off.stderr
    before = hosts.tx_bytes(0) + hosts.tx_bytes(1)
    bag, _, elapsed = _run_two_hosts(hosts, scn, tmp_path / "lock", domain_id, False)
    crossed = hosts.tx_bytes(0) + hosts.tx_bytes(1) - before
    topics = [t.name for t in c.tick_topics(False)] + [c.SCENARIO.name]
    assert compare_bags(tmp_path / "off", bag, topics) == []
    assert len(read_run(bag).stamps_ns) == 500
    # every tick's measurement, setpoint and three commands went over the pair
    assert crossed > 500 * 5 * 60, crossed
    print(f"two hosts, lockstep: 500 ticks in {elapsed:.1f} s (with start-up), "
          f"{crossed / 1e6:.2f} MB over the veth pair")


def test_realtime_run_over_the_veth_pair_reports_misses_and_latency(hosts, scenario_file,
                                                                   domain_id, tmp_path):
    # 1 kHz across seven processes on two shared cores misses many deadlines (README:
    # Speed); the figures are reported, not judged, and a generous watchdog keeps it running
    scn = scenario_file("twohost_rt", extra="duration_s: 0.5\nsafety: {watchdog_ticks: 500}\n")
    bag, stats, elapsed = _run_two_hosts(hosts, scn, tmp_path / "rt", domain_id, True)
    fig = json.loads(stats.read_text())
    assert fig["ticks"] == 500 and len(read_run(bag).stamps_ns) == 500
    assert set(fig["deadline_misses"]) == {"x", "y", "z"}
    assert all(0 <= m <= 500 for m in fig["deadline_misses"].values())
    p50, p99 = fig["latency_p50_s"], fig["latency_p99_s"]
    # latencies are those of the commands on time: none when a heavily loaded machine made
    # every axis miss every tick (seen once beside two busy loops, load average 17)
    if any(m < 500 for m in fig["deadline_misses"].values()):
        assert math.isfinite(p50) and 0 < p50 <= p99 < 1.0
    else:  # the figures file is JSON: no latency is null
        assert p50 is None and p99 is None
    print(f"two hosts, real time at 1 kHz: deadline misses {fig['deadline_misses']}, "
          f"latency p50 {(p50 or math.nan) * 1e3:.2f} ms p99 {(p99 or math.nan) * 1e3:.2f} ms, "
          f"faults {fig['faults']}, "
          f"{elapsed:.1f} s with start-up")
