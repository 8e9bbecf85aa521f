"""Bags read back with the values written, through rosbags and an independent MCAP reader."""

from __future__ import annotations

import numpy as np
import yaml
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader

from mill_bag.bagio import compare_bags, raw_messages, read_run
from mill_common import contract as c
from mill_sim.offline import simulate, write_bag
from mill_sim.scenario import parse_scenario

from .conftest import CCPID, HINF, short_scenario


def test_bag_roundtrip_is_exact(tmp_path):
    text = short_scenario(HINF, "disturbance:\n  - {type: sinusoid, amplitude_um: 5, "
                                "frequency_rad_s: 30}\n")
    scn = parse_scenario(text, "roundtrip")
    log = simulate(scn)
    bag = tmp_path / "roundtrip"
    write_bag(bag, log)
    assert (bag / "metadata.yaml").is_file() and (bag / "roundtrip.mcap").is_file()
    run = read_run(bag)
    ref = log.to_run_data()
    n = scn.n_ticks
    assert len(run.stamps_ns) == n
    assert run.stamps_ns[0] == 1_000_000_000 and run.stamps_ns[1] - run.stamps_ns[0] == 1_000_000
    for field in ("setpoint", "setpoint_velocity", "tangent", "measured", "true_position",
                  "disturbance", "effort", "saturated", "tracking", "contour",
                  "contour_magnitude"):
        assert np.array_equal(getattr(run, field), getattr(ref, field)), field
    assert run.cc_correction is None
    assert run.scenario_text.endswith(text)


def test_bag_metadata_and_independent_reader(tmp_path):
    scn = parse_scenario(short_scenario(CCPID, "duration_s: 0.2\n"), "cc")
    bag = tmp_path / "cc"
    write_bag(bag, simulate(scn))
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["storage_identifier"] == "mcap"
    counts = {t["topic_metadata"]["name"]: t["message_count"]
              for t in meta["topics_with_message_count"]}
    for topic in c.tick_topics(cross_coupled=True):
        assert counts[topic.name] == 200, topic.name
    assert counts[c.SCENARIO.name] == 1
    # log time == header stamp, for every message, read by the mcap package
    with open(bag / "cc.mcap", "rb") as f:
        reader = make_reader(f)
        seen = 0
        for schema, _channel, message in reader.iter_messages(topics=[c.JOINT_STATES.name]):
            assert schema.name == "sensor_msgs/msg/JointState"
            assert message.log_time == 1_000_000_000 + seen * 1_000_000
            seen += 1
        assert seen == 200
    with AnyReader([bag]) as r:
        conns = [x for x in r.connections if x.topic == c.CC_CORRECTION.name]
        msgs = [r.deserialize(raw, conn.msgtype) for conn, _, raw in r.messages(conns)]
        assert len(msgs) == 200 and msgs[0].header.frame_id == "machine"


def test_compare_bags_fails_on_a_contract_topic_absent_from_both(tmp_path):
    scn = parse_scenario(short_scenario(HINF, "duration_s: 0.05\n"), "a")
    log = simulate(scn)
    write_bag(tmp_path / "a", log)
    write_bag(tmp_path / "b", log)
    topics = [t.name for t in c.tick_topics(False)] + [c.SCENARIO.name]
    assert compare_bags(tmp_path / "a", tmp_path / "b", topics) == []
    # an H-inf run records no cross-coupling correction: asked for, that is a difference
    assert compare_bags(tmp_path / "a", tmp_path / "b", [*topics, c.CC_CORRECTION.name]) == [
        "/mill/cc_correction: absent from the first and the second bag"]
    # a recorded topic without messages (no fault) is present and equal in both
    assert raw_messages(tmp_path / "a")[c.FAULT.name] == []
    assert compare_bags(tmp_path / "a", tmp_path / "b", [c.FAULT.name]) == []
    # absent from one bag only: named as such
    cc = parse_scenario(short_scenario(CCPID, "duration_s: 0.05\n"), "cc")
    write_bag(tmp_path / "cc", simulate(cc))
    assert compare_bags(tmp_path / "a", tmp_path / "cc", [c.CC_CORRECTION.name]) == [
        "/mill/cc_correction: absent from the first bag"]
