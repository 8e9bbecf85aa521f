"""BagRecorder (durable raw-CDR recording) and recover() on real files, incl. a SIGKILL."""

from __future__ import annotations

import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader

from mill_bag import bagio
from mill_bag.recording import BagRecorder, header_stamped, stamp_of_cdr
from mill_bag.recovery import BagComplete, RecoverError, recover
from mill_common import contract as c

TOPICS = c.tick_topics(cross_coupled=True, simulated=True)  # 9 messages per tick
RATE_HZ = 1000.0


def tick_messages(enc: bagio.Encoder, k: int) -> list[tuple[str, int, bytes]]:
    """(topic, t_ns, cdr) of tick k's messages, values a deterministic function of k."""
    t = c.stamp_ns(k, RATE_HZ)
    v = (k * 1e-6, -k * 1e-6, 0.5)
    out = [
        (c.JOINT_STATES.name, t, enc.joint_state(t, v)),
        (c.SETPOINT.name, t, enc.setpoint(t, v, v, v, (1.0, 0.0, 0.0))),
        (c.CONTOUR_ERROR.name, t, enc.contour(t, v, v, 1e-6 * k)),
        (c.CC_CORRECTION.name, t, enc.vector3_stamped(t, v)),
        (c.DISTURBANCE.name, t, enc.vector3_stamped(t, v)),
        (c.TRUE_POSITION.name, t, enc.point_stamped(t, v)),
    ]
    out += [(c.COMMANDS[a].name, t, enc.command(t, 0.1 * k, k % 2 == 0)) for a in c.AXES]
    return out


def read_any(bagdir: Path) -> dict[str, list[tuple[int, bytes]]]:
    got: dict[str, list[tuple[int, bytes]]] = {}
    with AnyReader([bagdir], default_typestore=bagio.typestore()) as r:
        for conn, t, raw in r.messages():
            got.setdefault(conn.topic, []).append((t, bytes(raw)))
            if conn.msgtype != "std_msgs/msg/String":
                r.deserialize(raw, conn.msgtype)  # decodes with the bag's own definitions
    return got


def read_mcap(bagdir: Path) -> dict[str, list[tuple[int, bytes]]]:
    got: dict[str, list[tuple[int, bytes]]] = {}
    with (bagdir / f"{bagdir.name}.mcap").open("rb") as f:
        for _, channel, msg in make_reader(f).iter_messages(log_time_order=False):
            got.setdefault(channel.topic, []).append((msg.log_time, bytes(msg.data)))
    return got


def test_stamp_of_cdr_every_contract_type():
    enc = bagio.Encoder()
    ts = bagio.typestore()
    t = 1_234_567_891_011
    clock = ts.types["rosgraph_msgs/msg/Clock"]
    time_ = ts.types["builtin_interfaces/msg/Time"]
    stamped = {
        c.JOINT_STATES.msgtype: enc.joint_state(t, (1, 2, 3)),
        c.SETPOINT.msgtype: enc.setpoint(t, (1, 2, 3), (0, 0, 0), (0, 0, 0), (1, 0, 0)),
        c.COMMANDS["x"].msgtype: enc.command(t, 1.5, True),
        c.CONTOUR_ERROR.msgtype: enc.contour(t, (1, 2, 3), (1, 2, 3), 4.0),
        c.CC_CORRECTION.msgtype: enc.vector3_stamped(t, (1, 2, 3)),
        c.TRUE_POSITION.msgtype: enc.point_stamped(t, (1, 2, 3)),
        c.FAULT.msgtype: enc.fault(t, "x", "following_error", "too far"),
        c.CLOCK.msgtype: bytes(ts.serialize_cdr(
            clock(clock=time_(sec=t // 10**9, nanosec=t % 10**9)), c.CLOCK.msgtype)),
    }
    all_types = {tp.msgtype for tp in (c.SETPOINT, c.JOINT_STATES, c.CONTOUR_ERROR, c.FAULT,
                                       c.CC_CORRECTION, c.DISTURBANCE, c.TRUE_POSITION,
                                       c.ESTOP, c.CLOCK, c.SCENARIO, *c.COMMANDS.values())}
    assert set(stamped) == {m for m in all_types if header_stamped(m)}
    assert not header_stamped(c.ESTOP.msgtype) and not header_stamped(c.SCENARIO.msgtype)
    for msgtype, data in stamped.items():
        assert stamp_of_cdr(data) == t, msgtype
        assert stamp_of_cdr(memoryview(data)) == t, msgtype
    data = stamped[c.JOINT_STATES.msgtype]
    with pytest.raises(ValueError, match="little-endian"):
        stamp_of_cdr(b"\x00\x00" + data[2:])  # big-endian CDR
    with pytest.raises(ValueError, match="too short"):
        stamp_of_cdr(data[:10])


def test_close_gives_valid_bag_identical_bytes_and_stamps(tmp_path: Path):
    enc = bagio.Encoder()
    bagdir = tmp_path / "run"
    written: dict[str, list[tuple[int, bytes]]] = {}
    with BagRecorder(bagdir, TOPICS, flush_messages=700) as rec:
        rec.add_topic(c.SCENARIO.name, c.SCENARIO.msgtype)
        rec.add_topic("/mill/extra", "mill_msgs/msg/Extra", msgdef="float64 value\n")
        text = enc.string("rate_hz: 1000\n")
        rec.write(c.SCENARIO.name, c.DEFAULT_T0_NS, text)
        written[c.SCENARIO.name] = [(c.DEFAULT_T0_NS, text)]
        for k in range(1000):
            for topic, t, data in tick_messages(enc, k):
                rec.write(topic, stamp_of_cdr(data), data)
                written.setdefault(topic, []).append((t, data))
        assert rec.flushes >= 12  # 9000 messages / 700
        assert not (bagdir / "metadata.yaml").exists()  # only written on close
    rec.close()  # idempotent
    assert rec.closed and (bagdir / "metadata.yaml").is_file()
    assert rec.counts == {topic: len(v) for topic, v in written.items()} | {"/mill/extra": 0}
    assert read_any(bagdir) == written
    assert read_mcap(bagdir) == written
    with pytest.raises(BagComplete, match="bag is complete, nothing to recover"):
        recover(bagdir)
    with pytest.raises(RuntimeError, match="closed"):
        rec.write(c.JOINT_STATES.name, 0, b"")
    # Killed after the MCAP file was closed but before metadata.yaml was written.
    (bagdir / "metadata.yaml").unlink()
    res = recover(bagdir)
    assert res.counts == rec.counts and res.stop_reason == "data end"
    assert res.types[c.SETPOINT.name] == c.SETPOINT.msgtype
    assert (res.start_ns, res.end_ns) == (c.stamp_ns(0, RATE_HZ), c.stamp_ns(999, RATE_HZ))
    assert read_any(bagdir) == written


def test_bad_topic_type_leaves_no_bag(tmp_path: Path):
    with pytest.raises(ValueError, match="unknown message type"):
        BagRecorder(tmp_path / "b", [c.Topic("/x", "nope_msgs/msg/Nope")])
    assert not (tmp_path / "b").exists()


def test_flush_by_wall_time_and_recover_truncated(tmp_path: Path):
    """A fake clock drives the time-based flush; cuts of the file at flush boundaries and
    inside records recover exactly the messages of the complete chunks."""
    now = [0.0]
    enc = bagio.Encoder()
    bagdir = tmp_path / "bag"
    rec = BagRecorder(bagdir, TOPICS, flush_period_s=0.5, flush_messages=10**9,
                      fsync="inline", clock=lambda: now[0])
    mcap_path = bagdir / "bag.mcap"
    sizes = []
    for k in range(250):
        for topic, t, data in tick_messages(enc, k):
            rec.write(topic, t, data)
        now[0] = (k + 1) * 5 / 1000  # 5 ms per tick: a flush every 100 ticks
        rec.flush_if_due()  # as the node's timer would
        sizes.append(mcap_path.stat().st_size)
    assert rec.flushes == 2  # at 0.5 s and 1.0 s
    assert rec.durable_counts == dict.fromkeys(rec.counts, 200)  # ticks 0..199
    assert sizes[98] == 0 < sizes[99] == sizes[198] < sizes[199] == sizes[-1]
    # The file as a SIGKILL leaves it, and cut inside each chunk and its message indexes.
    full = mcap_path.read_bytes()
    s1 = sizes[99]
    for cut, ticks in [(len(full), 200), (s1, 100), (s1 + 5000, 100), (s1 - 1, 100),
                       (200, 0)]:
        victim = tmp_path / f"cut{cut}"
        victim.mkdir()
        (victim / "cut.mcap").write_bytes(full[:cut])
        res = recover(victim)
        if ticks == 0:  # the first chunk also holds the schemas and channels
            assert res.counts == {} and res.start_ns is None
            assert read_any(victim) == {}
            continue
        assert res.counts == dict.fromkeys(rec.counts, ticks), cut
        assert res.start_ns == c.stamp_ns(0, RATE_HZ)
        assert res.end_ns == c.stamp_ns(ticks - 1, RATE_HZ)
        assert res.broken_path == victim / "cut.mcap.broken"
        assert res.broken_path.read_bytes() == full[:cut]
        got = read_any(victim)
        assert got == read_mcap(victim)
        want = {}
        for k in range(ticks):
            for topic, t, data in tick_messages(enc, k):
                want.setdefault(topic, []).append((t, data))
        assert got == want
        with pytest.raises(BagComplete, match="complete"):
            recover(victim)
    rec.close()


def test_recover_rejects_non_bags(tmp_path: Path):
    with pytest.raises(RecoverError, match="no such bag directory"):
        recover(tmp_path / "missing")
    (tmp_path / "file").write_text("x")
    with pytest.raises(RecoverError, match="is a file"):
        recover(tmp_path / "file")
    (tmp_path / "empty").mkdir()
    with pytest.raises(RecoverError, match="MCAP directory"):
        recover(tmp_path / "empty")
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "junk.mcap").write_bytes(b"not an mcap file")
    with pytest.raises(RecoverError, match="bad magic"):
        recover(tmp_path / "junk")
    assert (tmp_path / "junk" / "junk.mcap").read_bytes() == b"not an mcap file"


CHILD = """
import os, signal, sys, time
sys.path[:0] = {paths!r}
from test_recording import TOPICS, tick_messages
from mill_bag import bagio
from mill_bag.recording import BagRecorder
enc = bagio.Encoder()
ticks = [tick_messages(enc, k) for k in range({n})]  # encode before the clock starts
rec = BagRecorder({bag!r}, TOPICS, flush_period_s={period})
t0 = time.monotonic()
for k in range({n}):
    delay = t0 + k * 1e-3 - time.monotonic()
    if delay > 0:
        time.sleep(delay)
    for topic, t, data in ticks[k]:
        rec.write(topic, t, data)
print(rec.flushes, time.monotonic() - t0, flush=True)
os.kill(os.getpid(), signal.SIGKILL)
"""


def test_sigkill_then_recover_loses_at_most_one_flush_period(tmp_path: Path):
    n, period = 3000, 0.5
    bag = tmp_path / "killed"
    src = Path(__file__).resolve().parents[2] / "src"
    paths = [str(Path(__file__).parent), *(str(p) for p in src.iterdir() if p.is_dir())]
    script = textwrap.dedent(CHILD).format(paths=paths, n=n, bag=str(bag), period=period)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    flushes, wall_s = proc.stdout.split()
    assert not (bag / "metadata.yaml").exists()
    with pytest.raises(Exception):  # noqa: B017 - unreadable as left by the kill
        AnyReader([bag]).open()

    res = recover(bag)
    recovered = min(res.counts.values())
    lost = n - recovered
    print(f"SIGKILL after {n} ticks in {float(wall_s):.2f} s, {flushes} flushes: "
          f"{recovered} recovered, {lost} ticks lost (flush period {period} s)")
    assert set(res.counts) == {t.name for t in TOPICS}
    assert 0 <= lost <= 1000  # at most 1 s at 1 kHz (the flush period bounds it to ~0.5 s)
    assert res.end_ns <= c.stamp_ns(n - 1, RATE_HZ)  # nothing after the kill
    got = read_any(bag)
    assert got == read_mcap(bag)
    enc = bagio.Encoder()
    for topic, msgs in got.items():
        # every tick 0..m-1, in order, byte-identical, log time == header stamp
        m = len(msgs)
        assert m >= n - 1000, topic
        assert [t for t, _ in msgs] == [c.stamp_ns(k, RATE_HZ) for k in range(m)]
        assert all(stamp_of_cdr(d) == t for t, d in msgs)
    # a flush may fall inside a tick: per-topic counts differ by at most one tick
    assert max(res.counts.values()) - min(res.counts.values()) <= 1
    for topic in got:
        for k in (0, len(got[topic]) - 1):
            assert (topic, *got[topic][k]) in tick_messages(enc, k)
    assert (bag / "killed.mcap.broken").is_file()
    shutil.rmtree(bag)
