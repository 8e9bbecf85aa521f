"""Fast DDS shared-memory segments of killed processes: counted and removed, a live
process's never (mill_ros.fastdds_shm, `millctl shm`). Real processes, real locks, real
Fast DDS segments in /dev/shm."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from mill_graph.rosenv import executable_path
from mill_ros.fastdds_shm import SHM_DIR, clean_segments, scan_segments

MILLCTL = str(executable_path("mill_bringup", "millctl"))

HOLD_LOCK = """
import fcntl, os, sys, time
fd = os.open(sys.argv[1], os.O_RDONLY | os.O_CREAT, 0o666)
fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
print("locked", flush=True)
time.sleep(60)
"""

NODE = """
import sys, time
import rclpy
from std_msgs.msg import String
rclpy.init()
node = rclpy.create_node(sys.argv[1])
pub = node.create_publisher(String, "shm_probe", 10)
print("up", flush=True)
end = time.monotonic() + 60
while rclpy.ok() and time.monotonic() < end:  # SIGINT: rclpy's handler shuts it down
    pub.publish(String(data="x"))
    time.sleep(0.05)
"""


def _locker(lock: Path) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-c", HOLD_LOCK, str(lock)],
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None and proc.stdout.readline().strip() == "locked"
    return proc


def _kill(proc: subprocess.Popen) -> None:
    proc.send_signal(signal.SIGKILL)
    proc.wait()


def test_only_segments_whose_owner_is_gone_are_removed(tmp_path):
    """Fast DDS's protocol in a private directory: a segment and its `_el` lock file, the
    lock held by its owner process; one owner alive, one SIGKILLed, a segment whose lock
    file is gone, a lock file whose segment is gone; port files are not segments."""
    names = {k: f"fastrtps_{i:016x}" for i, k in enumerate(("live", "killed", "nolock", "bare"))}
    for k in ("live", "killed", "nolock"):
        (tmp_path / names[k]).write_bytes(b"\1" * 8192)
    live = _locker(tmp_path / f"{names['live']}_el")
    killed = _locker(tmp_path / f"{names['killed']}_el")
    _locker_bare = _locker(tmp_path / f"{names['bare']}_el")
    _kill(_locker_bare)
    ports = ["fastrtps_port7411", "fastrtps_port7411_el", "sem.fastrtps_port7411_mutex"]
    for p in ports:
        (tmp_path / p).write_bytes(b"")
    try:
        assert scan_segments(tmp_path).stale == 2  # the SIGKILLed owner's lock is held yet
        _kill(killed)
        before = sorted(os.listdir(tmp_path))
        seen = scan_segments(tmp_path)
        assert (seen.in_use, seen.stale, seen.removed) == (1, 3, False)
        assert sorted(os.listdir(tmp_path)) == before  # counting removes nothing
        rep = clean_segments(tmp_path)
        assert (rep.in_use, rep.stale, rep.removed) == (1, 3, True)
        assert rep.stale_bytes >= 2 * 8192 and rep.in_use_bytes >= 8192
        assert sorted(os.listdir(tmp_path)) == sorted(
            [names["live"], f"{names['live']}_el", *ports])
        assert live.poll() is None  # the live owner still holds its lock
    finally:
        _kill(live)


def _owned_segments(pid: int) -> set[str]:
    """The Fast DDS data segments whose `_el` lock `pid` holds (/proc/locks)."""
    inodes = set()
    with open("/proc/locks") as fh:
        for line in fh:
            f = line.split()
            if len(f) >= 6 and f[1] == "FLOCK" and f[4] == str(pid):
                inodes.add(int(f[5].split(":")[2]))
    return {n[:-3] for n in os.listdir(SHM_DIR)
            if n.endswith("_el") and not n.startswith("fastrtps_port")
            and _ino(SHM_DIR / n) in inodes}


def _ino(path: Path) -> int:
    try:
        return path.stat().st_ino
    except FileNotFoundError:
        return -1


def test_killed_nodes_segments_are_removed_a_live_nodes_kept(domain_id):
    """Two real rclpy nodes: the SIGKILLed one's segments go (`millctl shm --clean`), the
    live one's stay and it goes on publishing. Each in a domain of its own: a participant
    that had the other's segment open would remove it itself once its owner is gone."""
    domains = (domain_id, 10 + (domain_id - 10 + 45) % 90)
    procs = [subprocess.Popen([sys.executable, "-c", NODE, f"shm_probe_{i}"], env={
        **os.environ, "ROS_DOMAIN_ID": str(d), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"},
        stdout=subprocess.PIPE, text=True) for i, d in enumerate(domains)]
    live, killed = procs
    try:
        for p in procs:
            assert p.stdout is not None and p.stdout.readline().strip() == "up"
        end = time.monotonic() + 20
        while not (_owned_segments(live.pid) and _owned_segments(killed.pid)):
            assert time.monotonic() < end, "no Fast DDS segment seen (SHM transport off?)"
            time.sleep(0.1)
        mine, dead = _owned_segments(live.pid), _owned_segments(killed.pid)
        _kill(killed)
        assert all((SHM_DIR / s).exists() for s in dead)  # left behind by the kill
        r = subprocess.run([MILLCTL, "shm", "--clean", "--json"], capture_output=True,
                           text=True)
        assert r.returncode == 0, r.stderr
        doc = json.loads(r.stdout)
        assert doc["removed"] is True and doc["stale"] >= len(dead) and doc["in_use"] >= 1
        assert not any((SHM_DIR / s).exists() or (SHM_DIR / f"{s}_el").exists() for s in dead)
        assert all((SHM_DIR / s).exists() and (SHM_DIR / f"{s}_el").exists() for s in mine)
        assert _owned_segments(live.pid) == mine and live.poll() is None
    finally:
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
                try:
                    p.wait(10)
                except subprocess.TimeoutExpired:
                    _kill(p)


def test_millctl_shm_counts_and_refuses_a_missing_directory(tmp_path, capsys):
    from mill_cli.cli import main

    (tmp_path / "fastrtps_00000000000000ab").write_bytes(b"\1" * 4096)
    assert main(["shm", "--dir", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"Fast DDS segments in {tmp_path}: 0 in use (0.0 MB), 1 of "
                          "ended processes")
    assert (tmp_path / "fastrtps_00000000000000ab").exists()
    assert main(["shm", "--dir", str(tmp_path / "nope")]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err == f"millctl: error: not a directory: {tmp_path / 'nope'}\n"


def test_only_regular_files_are_segments_or_locks(tmp_path):
    """A FIFO named like a segment's `_el` lock file (opening it for reading would wait for
    a writer forever) and directories named like a segment or a lock: `millctl shm --clean
    --dir` ends at once, counts the segment beside the FIFO as in use (its owner cannot be
    judged), and removes nothing."""
    seg, d1, d2 = (f"fastrtps_{i:016x}" for i in (1, 2, 3))
    (tmp_path / seg).write_bytes(b"\1" * 4096)
    os.mkfifo(tmp_path / f"{seg}_el")
    (tmp_path / d1).mkdir()  # a directory as a segment (no lock file: it looks ownerless)
    (tmp_path / f"{d2}_el").mkdir()  # a directory as a lock file whose segment is gone
    before = sorted(os.listdir(tmp_path))
    t0 = time.monotonic()
    r = subprocess.run([MILLCTL, "shm", "--clean", "--dir", str(tmp_path), "--json"],
                       capture_output=True, text=True, timeout=60)
    assert time.monotonic() - t0 < 30
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    doc = json.loads(r.stdout)
    assert (doc["in_use"], doc["stale"], doc["removed"]) == (1, 0, True)
    assert sorted(os.listdir(tmp_path)) == before
