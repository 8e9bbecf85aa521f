"""Bags at array speed: fixed CDR layouts, bulk MCAP chunks, the fast reader.

The reference everywhere is rosbags itself: its serializer for the message bytes and its
`Writer`, message by message, for the file.
"""

from __future__ import annotations

import dataclasses
import filecmp
import math
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer

from mill_bag import bagio, bagqos
from mill_bag.bagio import Encoder, RunData, _assemble, _read_rosbags, raw_messages, read_run
from mill_bag.bagread import cdr_strings, index_mcap
from mill_bag.recording import BagRecorder
from mill_bag.runbag import write_run_bag
from mill_common import contract as c
from mill_common.wire import LayoutMismatch, fault_message, layout, layouts, string_message
from mill_sim.offline import simulate
from mill_sim.scenario import parse_scenario

from .conftest import CCPID, short_scenario

ODD = [0.0, -0.0, 1.5e-300, -7.25, math.inf, -math.inf, math.nan, 1e308, 2.0**-1074]


def reference_messages(run: RunData, t0_ns: int) -> list[tuple[str, int, bytes]]:
    """The run's messages in write order, each serialized by rosbags (bagio.Encoder)."""
    enc = Encoder()
    out = [(c.SCENARIO.name, t0_ns, enc.string(run.scenario_text))]
    faults = sorted(run.faults)
    for k, t in enumerate(run.stamps_ns.tolist()):
        out.append((c.JOINT_STATES.name, t, enc.joint_state(t, run.measured[k])))
        out.append((c.SETPOINT.name, t, enc.setpoint(t, run.setpoint[k], run.setpoint_velocity[k],
                                                     run.setpoint_acceleration[k],
                                                     run.tangent[k])))
        out.append((c.CONTOUR_ERROR.name, t, enc.contour(t, run.tracking[k], run.contour[k],
                                                         float(run.contour_magnitude[k]))))
        if run.cc_correction is not None:
            out.append((c.CC_CORRECTION.name, t, enc.vector3_stamped(t, run.cc_correction[k])))
        for j, a in enumerate(c.AXES):
            out.append((c.COMMANDS[a].name, t, enc.command(t, float(run.effort[k, j]),
                                                           bool(run.saturated[k, j]))))
        out.append((c.DISTURBANCE.name, t, enc.vector3_stamped(t, run.disturbance[k])))
        out.append((c.TRUE_POSITION.name, t, enc.point_stamped(t, run.true_position[k])))
        while faults and faults[0][0] == t:
            ts, axis, code, detail = faults.pop(0)
            out.append((c.FAULT.name, ts, enc.fault(ts, axis, code, detail)))
    return out


def rosbags_write(path: Path, topics: list[c.Topic], messages, close_every: int = 0) -> None:
    """rosbags' Writer, one message at a time (closing the chunk every `close_every`
    messages, as the recorder's flushes do)."""
    w = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    w.open()
    conns = {t.name: w.add_connection(t.name, t.msgtype, typestore=bagio.typestore(),
                                      offered_qos_profiles=bagqos.contract_qos(t))
             for t in topics}
    for i, (topic, t, data) in enumerate(messages, 1):
        w.write(conns[topic], t, data)
        if close_every and i % close_every == 0 and w.storage.chunk.msgs:
            w.storage.close_chunk()
    w.close()


def same_bag(a: Path, b: Path) -> None:
    """Both directories hold the same bytes (the .mcap file named after the directory)."""
    assert a.name == b.name
    assert filecmp.cmp(a / f"{a.name}.mcap", b / f"{b.name}.mcap", shallow=False)
    assert (a / "metadata.yaml").read_text() == (b / "metadata.yaml").read_text()


@pytest.fixture(scope="module")
def cc_run() -> RunData:
    """3.5 s of a cross-coupled run (about 2.6 MB: three MCAP chunks) with a fault."""
    scn = parse_scenario(short_scenario(CCPID, "duration_s: 3.5\n"), "bulk")
    run = simulate(scn).to_run_data()
    stamp = int(run.stamps_ns[1234])
    return dataclasses.replace(run, faults=[(stamp, "y", "FOLLOWING_ERROR", "0.1 mm > 0.05 mm")])


def test_layouts_are_rosbags_bytes_for_any_values() -> None:
    enc = Encoder()
    rng = np.random.default_rng(1)
    t = np.array([1_000_000_000, 4_294_967_295_999_999_999 // 2, 7])
    for trial in range(len(ODD)):
        v = rng.normal(size=(3, 13)) * 10.0 ** rng.integers(-9, 3)
        v[trial % 3, trial] = ODD[trial]
        sat = np.array([True, False, trial % 2 == 0])
        want = {
            c.JOINT_STATES.name: [enc.joint_state(int(t[k]), v[k, :3]) for k in range(3)],
            c.SETPOINT.name: [enc.setpoint(int(t[k]), v[k, :3], v[k, 3:6], v[k, 6:9], v[k, 9:12])
                              for k in range(3)],
            c.CONTOUR_ERROR.name: [enc.contour(int(t[k]), v[k, :3], v[k, 3:6], float(v[k, 6]))
                                   for k in range(3)],
            c.DISTURBANCE.name: [enc.vector3_stamped(int(t[k]), v[k, :3]) for k in range(3)],
            c.TRUE_POSITION.name: [enc.point_stamped(int(t[k]), v[k, :3]) for k in range(3)],
            c.COMMANDS["y"].name: [enc.command(int(t[k]), float(v[k, 0]), bool(sat[k]))
                                   for k in range(3)],
        }
        fields = {
            c.JOINT_STATES.name: {"position": v[:, :3]},
            c.SETPOINT.name: {"position": v[:, :3], "velocity": v[:, 3:6],
                              "acceleration": v[:, 6:9], "tangent": v[:, 9:12]},
            c.CONTOUR_ERROR.name: {"tracking_error": v[:, :3], "contour_error": v[:, 3:6],
                                   "magnitude": v[:, 6]},
            c.DISTURBANCE.name: {"vector": v[:, :3]},
            c.TRUE_POSITION.name: {"point": v[:, :3]},
            c.COMMANDS["y"].name: {"effort": v[:, 0], "saturated": sat},
        }
        for topic, msgs in want.items():
            lay = layout(topic)
            got = lay.encode(t, **fields[topic])
            assert [bytes(r) for r in got] == msgs, topic
            stamps, back = lay.decode(got)
            assert stamps.tolist() == t.tolist()
            for name, arr in fields[topic].items():
                b = back[name].reshape(np.shape(arr))
                assert np.asarray(arr).tobytes() == b.astype(np.asarray(arr).dtype).tobytes()


def test_layout_refuses_other_shapes() -> None:
    ts = bagio.typestore()
    types = ts.types
    head = types["std_msgs/msg/Header"](stamp=types["builtin_interfaces/msg/Time"](sec=1,
                                                                                   nanosec=0),
                                        frame_id=c.FRAME_ID)
    four = types["sensor_msgs/msg/JointState"](
        header=head, name=["x", "y", "z", "w"], position=np.zeros(4), velocity=np.zeros(0),
        effort=np.zeros(0))
    lay = layout(c.JOINT_STATES.name)
    data = bagio.wire_form(ts.serialize_cdr(four, "sensor_msgs/msg/JointState"))
    assert len(data) != lay.size
    other_frame = bytearray(lay.encode(np.array([5]), position=np.ones((1, 3)))[0])
    other_frame[20] ^= 0x20  # 'machine' -> 'Machine'
    with pytest.raises(LayoutMismatch):
        lay.decode(np.frombuffer(bytes(other_frame), np.uint8)[None, :])


def test_bulk_bag_is_the_per_message_bag_byte_for_byte(tmp_path, cc_run) -> None:
    t0 = int(cc_run.stamps_ns[0])
    msgs = reference_messages(cc_run, t0)
    topics = c.tick_topics(True) + [c.SCENARIO, c.FAULT]
    (tmp_path / "ref").mkdir()
    (tmp_path / "bulk").mkdir()
    rosbags_write(tmp_path / "ref" / "bag", topics, msgs)
    write_run_bag(tmp_path / "bulk" / "bag", cc_run, t0)
    same_bag(tmp_path / "ref" / "bag", tmp_path / "bulk" / "bag")
    assert len(index_mcap(tmp_path / "bulk" / "bag" / "bag.mcap").channels) == len(topics)
    # message by message, as the bag readers see them
    got = raw_messages(tmp_path / "bulk" / "bag")
    for topic, t, data in msgs:
        assert got[topic].pop(0) == (t, data)
    assert all(not v for v in got.values())


def test_recorder_writes_rosbags_chunks_at_its_flushes(tmp_path, cc_run) -> None:
    """The recorder node's path: messages one by one, a flush every 700 messages."""
    msgs = reference_messages(cc_run, int(cc_run.stamps_ns[0]))
    topics = c.tick_topics(True) + [c.SCENARIO, c.FAULT]
    (tmp_path / "ref").mkdir()
    (tmp_path / "rec").mkdir()
    rosbags_write(tmp_path / "ref" / "bag", topics, msgs, close_every=700)
    with BagRecorder(tmp_path / "rec" / "bag", topics, flush_period_s=1e9, flush_messages=700,
                     fsync="off") as bag:
        for topic, t, data in msgs:
            bag.write(topic, t, data)
        assert bag.flushes == len(msgs) // 700
    same_bag(tmp_path / "ref" / "bag", tmp_path / "rec" / "bag")


def test_bulk_bag_reads_with_rosbags_and_mcap(tmp_path, cc_run) -> None:
    bag = tmp_path / "bag"
    write_run_bag(bag, cc_run, int(cc_run.stamps_ns[0]))
    n = len(cc_run.stamps_ns)
    with AnyReader([bag]) as r:
        counts = {x.topic: x.msgcount for x in r.connections}
        conn = next(x for x in r.connections if x.topic == c.COMMANDS["z"].name)
        efforts = [r.deserialize(raw, conn.msgtype).effort
                   for _, _, raw in r.messages(connections=[conn])]
    assert counts[c.JOINT_STATES.name] == n and counts[c.FAULT.name] == 1
    assert efforts == cc_run.effort[:, 2].tolist()
    with open(bag / "bag.mcap", "rb") as f:
        seen = sum(1 for _ in make_reader(f).iter_messages(topics=[c.CC_CORRECTION.name]))
    assert seen == n


def runs_equal(a: RunData, b: RunData) -> None:
    for f in dataclasses.fields(RunData):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and np.array_equal(x, y, equal_nan=True), f.name
        else:
            assert x == y, f.name


def test_fast_reader_equals_rosbags_reader(tmp_path, cc_run) -> None:
    bag = tmp_path / "bag"
    write_run_bag(bag, cc_run, int(cc_run.stamps_ns[0]))
    fast = read_run(bag)
    runs_equal(fast, _assemble(bag, *_read_rosbags(bag, None)))
    assert fast.faults == cc_run.faults
    assert np.array_equal(fast.effort, cc_run.effort)
    assert np.array_equal(fast.setpoint_acceleration, cc_run.setpoint_acceleration)
    # a subset of topics reads as NaN elsewhere, the same through both readers
    some = read_run(bag, topics=[c.COMMANDS["x"].name])
    runs_equal(some, _assemble(bag, *_read_rosbags(bag, {c.COMMANDS["x"].name,
                                                         c.JOINT_STATES.name,
                                                         c.SCENARIO.name})))
    assert np.isnan(some.tracking).all() and not np.isnan(some.effort[:, 0]).any()


def test_foreign_bags_fall_back_to_rosbags(tmp_path, cc_run) -> None:
    """A compressed bag (as `ros2 bag record` can write) is read through rosbags."""
    msgs = reference_messages(cc_run, int(cc_run.stamps_ns[0]))
    bag = tmp_path / "zstd"
    w = Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP)
    w.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    w.open()
    topics = c.tick_topics(True) + [c.SCENARIO, c.FAULT]
    conns = {t.name: w.add_connection(t.name, t.msgtype, typestore=bagio.typestore())
             for t in topics}
    for topic, t, data in msgs:
        w.write(conns[topic], t, data)
    w.close()
    assert index_mcap(bag / "zstd.mcap") is None
    ref = tmp_path / "plain"
    write_run_bag(ref, cc_run, int(cc_run.stamps_ns[0]))
    runs_equal(dataclasses.replace(read_run(bag), name="x"),
               dataclasses.replace(read_run(ref), name="x"))


def test_cdr_strings() -> None:
    enc = Encoder()
    assert cdr_strings(enc.string("a: 1\n"), 1, False) == ["a: 1\n"]
    assert cdr_strings(enc.fault(5, "", "ESTOP", "pressed"), 3, True) == ["", "ESTOP", "pressed"]
    with pytest.raises(ValueError):
        cdr_strings(b"\x01\x00\x00\x00" + enc.string("x")[4:], 1, False)
    assert set(layouts()) == {t.name for t in c.tick_topics(True)}
    for text in ("", "x", "ab", "abc", "abcd", "# mill scenario: \u00e9t\u00e9\n"):
        assert string_message(text) == enc.string(text)
        for axis in ("", "y"):
            assert fault_message(1_500_000_007, axis, text, text * 3) == enc.fault(
                1_500_000_007, axis, text, text * 3)


def test_pack_and_unpack_one_message() -> None:
    """The per-message packers (raw publishing) give rosbags' bytes; unpack reads them."""
    enc = Encoder()
    t = 1_234_567_891_000
    v = [0.1 * i - 0.5 for i in range(12)]
    cases = {
        c.JOINT_STATES.name: (v[:3], enc.joint_state(t, v[:3])),
        c.SETPOINT.name: (v, enc.setpoint(t, v[0:3], v[3:6], v[6:9], v[9:12])),
        c.CONTOUR_ERROR.name: (v[:7], enc.contour(t, v[0:3], v[3:6], v[6])),
        c.CC_CORRECTION.name: (v[:3], enc.vector3_stamped(t, v[:3])),
        c.TRUE_POSITION.name: (v[:3], enc.point_stamped(t, v[:3])),
        c.COMMANDS["z"].name: ([-7.5, True], enc.command(t, -7.5, True)),
    }
    for topic, (values, want) in cases.items():
        lay = layout(topic)
        assert lay.packer()(t, *values) == want, topic
        assert list(lay.unpacker()(want)) == [t, *values], topic
    sp = layout(c.SETPOINT.name)
    assert sp.unpacker("position", "tangent")(cases[c.SETPOINT.name][1]) == (t, *v[0:3],
                                                                             *v[9:12])
    with pytest.raises(LayoutMismatch):
        sp.unpacker()(cases[c.JOINT_STATES.name][1][:40])


def test_fast_reader_reads_records_in_any_order(tmp_path, cc_run) -> None:
    """A recorder's bag has each tick's messages in arrival order, not tick-major: the
    gathers read it as they read the offline layout, equal to rosbags' reading."""
    msgs = reference_messages(cc_run, int(cc_run.stamps_ns[0]))
    rng = np.random.default_rng(3)
    head, body = msgs[:1], msgs[1:]
    order = np.lexsort((rng.random(len(body)), [t for _, t, _ in body]))  # shuffled per tick
    topics = c.tick_topics(True) + [c.SCENARIO, c.FAULT]
    rosbags_write(tmp_path / "bag", topics, head + [body[i] for i in order], close_every=333)
    index = index_mcap(tmp_path / "bag" / "bag.mcap")
    steps = np.diff(index.channels[c.SETPOINT.name].offsets)
    assert len(np.unique(steps)) > 50  # records unevenly spaced
    fast = read_run(tmp_path / "bag")
    runs_equal(fast, _assemble(tmp_path / "bag", *_read_rosbags(tmp_path / "bag", None)))
    assert np.array_equal(fast.effort, cc_run.effort)


def test_fast_reader_refuses_what_it_cannot_prove(tmp_path, cc_run) -> None:
    """An index entry that points at another channel's record is not read as data: the
    bag goes to rosbags."""
    bag = tmp_path / "bag"
    write_run_bag(bag, cc_run, int(cc_run.stamps_ns[0]))
    index = index_mcap(bag / "bag.mcap")
    sp, js = index.channels[c.SETPOINT.name], index.channels[c.JOINT_STATES.name]
    lay = layout(c.SETPOINT.name)
    assert np.array_equal(index.fields(sp, lay)["position"], cc_run.setpoint)
    sp.offsets = sp.offsets.copy()
    sp.offsets[7] = js.offsets[7]
    assert index.fields(sp, lay) is None
    sp.offsets[7] = len(index.data) - 10  # past the end of the file
    assert index.fields(sp, lay) is None
    with pytest.raises(ValueError):
        index.payload(sp, 7)


def test_layout_values_of_strided_rows() -> None:
    """`values` reads payload rows inside wider records (a view, not a copy) as `decode`
    reads contiguous ones, also into a preallocated output at an offset."""
    lay = layout(c.CONTOUR_ERROR.name)
    rng = np.random.default_rng(5)
    v = rng.normal(size=(6, 7))
    rows = lay.encode(np.arange(6) * 10, tracking_error=v[:, :3], contour_error=v[:, 3:6],
                      magnitude=v[:, 6])
    wide = np.zeros((6, lay.size + 31), np.uint8)
    wide[:, 31:] = rows
    out = lay.empty(9)
    lay.values(wide[:, 31:], out, 3)
    want = lay.decode(rows)[1]
    for name, arr in want.items():
        assert np.array_equal(out[name][3:], arr) and arr.tobytes() == lay.values(
            wide[:, 31:])[name].tobytes()
    wide[4, 31 + 14] ^= 1  # a byte of the frame id
    with pytest.raises(LayoutMismatch):
        lay.values(wide[:, 31:])


@pytest.mark.parametrize("text, plain", [
    ("rosbag2_bagfile_information: {version: 9}\n", True),
    ("a: 1\nrosbag2_bagfile_information:\n  version: 9\nb: [1, {c: 2}]\n", True),
    ("rosbag2_bagfile_information: 1\n", False),
    ("rosbag2_bagfile_information: [1]\n", False),
    ("- rosbag2_bagfile_information: {}\n", False),
    ("a:\n  rosbag2_bagfile_information: {}\n", False),
    ("rosbag2_bagfile_information: !!map {a: 1}\n", False),
    ("rosbag2_bagfile_information: &x {a: 1}\n", False),
    ("rosbag2_bagfile_information: {}\n---\nb: 1\n", False),
    ("plain words\n", False),
])
def test_plain_metadata_is_what_a_full_load_says(text, plain) -> None:
    """The event check accepts only what a full safe load accepts (it may pass the rest to
    that load, never accept more)."""
    import yaml

    from mill_bag.bagmeta import KEY, plain_metadata

    assert plain_metadata(text) is plain
    if plain:
        assert isinstance(yaml.safe_load(text)[KEY], dict)


@pytest.mark.parametrize("name", ["bag", "thesis_hinf-2.run", "b" * 60, "b" * 75, "7"])
def test_metadata_is_rosbags_own_text(tmp_path, cc_run, name) -> None:
    """BagRecorder's YAML (metadata.yaml, the MCAP metadata record, each channel's
    offered_qos_profiles) is ruamel's through rosbags, byte for byte: names near the line
    width, a digit name (quoted: ruamel's own emitter), a topic with no QoS profiles and
    one with no messages."""
    msgs = reference_messages(cc_run, int(cc_run.stamps_ns[0]))[:500]
    topics = c.tick_topics(True) + [c.SCENARIO, c.FAULT]
    (tmp_path / "ref").mkdir()
    (tmp_path / "rec").mkdir()
    extra = "/a/topic/of/another/tool/with/a/long/enough/name/to/reach/the/line/width"
    w = Writer(tmp_path / "ref" / name, version=9, storage_plugin=StoragePlugin.MCAP)
    w.open()
    conns = {t.name: w.add_connection(t.name, t.msgtype, typestore=bagio.typestore(),
                                      offered_qos_profiles=bagqos.contract_qos(t))
             for t in topics}
    w.add_connection(extra, "std_msgs/msg/String", typestore=bagio.typestore())
    for topic, t, data in msgs:
        w.write(conns[topic], t, data)
    w.close()
    with BagRecorder(tmp_path / "rec" / name, topics, flush_period_s=1e9,
                     flush_messages=2**40, fsync="off") as bag:
        bag.add_topic(extra, "std_msgs/msg/String")
        for topic, t, data in msgs:
            bag.write(topic, t, data)
    same_bag(tmp_path / "ref" / name, tmp_path / "rec" / name)


def test_block_yaml_is_ruamels_for_any_plain_scalar() -> None:
    """Strings the fast emitter writes unquoted are those ruamel writes unquoted, with the
    same line breaks after long keys; the others go to ruamel."""
    import random

    from mill_bag import bagmeta

    rng = random.Random(1)
    docs: list[object] = []
    for alphabet in ("ab1_./-09eE:+x", "yesnoNOtrufalsYNOFonul_/.", "az09_./-AZ #'\""):
        for n in range(1, 9):
            docs += [{"k": "".join(rng.choice(alphabet) for _ in range(n))} for _ in range(20)]
    for n in range(60, 80):
        docs += [{"k" * n: "v" * (80 - n)}, {"a": {"k" * n: "v" * (78 - n)}},
                 [{"k" * n: "v" * (78 - n)}], {"a": [{"k" * (n - 4): "v" * (80 - n)}]}]
    docs += [{"a": [], "b": {}, "c": None, "e": "", "f": True, "g": -3, "h": ["x" * 90],
              "i": [{"k": "y" * 78}], "j": 1.5}, [], {}]
    for doc in docs:
        assert bagmeta.block_yaml(doc) == bagmeta._ruamel(doc), doc
