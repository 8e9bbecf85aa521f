"""LiveServer against a real Foxglove client (Foxglove's ws-protocol client under node): a
recorded run teed into it as a recorder would (each connection's type and definition text,
each message's CDR bytes and log time) arrives whole, with schemas Foxglove's own parser
reads, decoded as rosbags decodes it; the planned path, latching, the clock and the errors."""

from __future__ import annotations

import socket
from pathlib import Path

import pytest
from rosbags.rosbag2 import Reader

from mill_cli.runs import run_scenario
from mill_common import contract as c
from mill_common import wire
from mill_live.msgdefs import definition, typestore
from mill_live.planned import MAX_POSES, PATH_TYPE, PLANNED_PATH, planned_points
from mill_live.server import TIME_STEP_NS, LiveServer, LiveServerError

from .foxglove_client import FoxgloveClient, payload, plain
from .live_scenario import SCENARIO


@pytest.fixture(scope="module")
def bag(tmp_path_factory) -> Path:
    """A short cross-coupled run recorded offline (every per-tick topic, the scenario)."""
    d = tmp_path_factory.mktemp("live")
    (d / "live.yaml").write_text(SCENARIO)
    run_scenario(str(d / "live.yaml"), "offline", str(d / "bag"), plots=False)
    return d / "bag"


def _recorded(bag: Path):
    """What a recorder holds: per topic (type, definition text), then every message."""
    with Reader(bag) as r:
        conns = {x.topic: (x.msgtype, x.msgdef.data) for x in r.connections}
        msgs = [(x.topic, t, bytes(raw)) for x, t, raw in r.messages()]
    return conns, msgs


def test_a_recorded_run_teed_into_the_server_reaches_a_foxglove_client(bag):
    conns, msgs = _recorded(bag)
    assert len(conns) >= 10 and len(msgs) >= 200 * 9  # 0.2 s at 1 kHz, cross-coupled
    ts = typestore()
    with LiveServer(port=0) as live, FoxgloveClient(live.url) as client:
        for topic, (msgtype, msgdef) in conns.items():
            live.channel(topic, msgtype, msgdef)
        client.wait_for(lambda cl: cl.subscribed() >= set(conns))
        # the server has the subscriptions once its listener counted them
        client.wait_for(lambda cl: all(live.subscribers(t) == 1 for t in conns))
        for topic, t, raw in msgs:
            live.publish(topic, t, raw)
        want = {t: sum(1 for m in msgs if m[0] == t) for t in conns}
        client.wait_for(lambda cl: all(len(cl.messages(t)) >= n for t, n in want.items())
                        and cl.messages(PLANNED_PATH))
        assert live.plan_error == "" and live.planned_paths == 1
    # every channel as the recorder declared it: cdr / ros2msg, its type, its definition text
    adv = {e["topic"]: e for e in client.of("advertise")}
    assert set(adv) == set(conns) | {PLANNED_PATH}
    for topic, (msgtype, msgdef) in conns.items():
        e = adv[topic]
        assert (e["encoding"], e["schemaEncoding"], e["schemaName"], e["schema"]) == (
            "cdr", "ros2msg", msgtype, msgdef)
    assert client.of("error") == []
    # every message once, in order, the same bytes and log time; Foxglove's reader decodes
    # it from the schema text as rosbags decodes it
    for topic, (msgtype, _) in conns.items():
        got = client.messages(topic)
        sent = [(t, raw) for tp, t, raw in msgs if tp == topic]
        assert [(e["logTime"], payload(e)) for e in got] == sent, topic
        for e, (_, raw) in zip(got, sent):
            assert e["error"] is None
            assert e["decoded"] == plain(ts.deserialize_cdr(raw, msgtype)), topic
    # the planned path: the setpoints of the scenario, stamped by tick, frame machine (a
    # subscription that lands while the path is published may get the latched path twice)
    paths = client.messages(PLANNED_PATH)
    assert paths and all(payload(e) == payload(paths[0]) for e in paths), len(paths)
    path = paths[0]
    assert adv[PLANNED_PATH]["schemaName"] == PATH_TYPE
    assert adv[PLANNED_PATH]["schema"] == definition(PATH_TYPE)
    p = path["decoded"]
    (scn,) = [raw for tp, _, raw in msgs if tp == c.SCENARIO.name]
    stamps, _ = planned_points(ts.deserialize_cdr(scn, "std_msgs/msg/String").data)
    assert 900 < len(stamps) <= MAX_POSES  # the whole circle: about 0.94 s at 1 kHz
    assert p["header"]["frame_id"] == c.FRAME_ID and len(p["poses"]) == len(stamps)
    setpoints = {t: ts.deserialize_cdr(raw, c.SETPOINT.msgtype).position
                 for tp, t, raw in msgs if tp == c.SETPOINT.name}
    common = 0
    for pose in p["poses"]:
        stamp = pose["header"]["stamp"]
        t = stamp["sec"] * 1_000_000_000 + stamp["nanosec"]
        if t in setpoints:
            common += 1
            sp = setpoints[t]
            assert [pose["pose"]["position"][a] for a in "xyz"] == [sp.x, sp.y, sp.z]
    assert common == 200  # every tick of the 0.2 s run is a pose of the path
    # the run's clock: announced at least every 20 ms of log time, never past the newest
    times = [e["timestamp"] for e in client.of("time")]
    newest = max(t for _, t, _ in msgs)
    assert times and times == sorted(times) and newest - TIME_STEP_NS < times[-1] <= newest


def test_a_late_client_gets_the_latched_scenario_and_planned_path_once(bag):
    conns, msgs = _recorded(bag)
    (scn,) = [(t, raw) for tp, t, raw in msgs if tp == c.SCENARIO.name]
    with LiveServer(port=0) as live:
        for topic, (msgtype, msgdef) in conns.items():
            live.channel(topic, msgtype, msgdef)
        for topic, t, raw in msgs:
            live.publish(topic, t, raw)
        with FoxgloveClient(live.url) as client:
            client.wait_for(lambda cl: cl.messages(c.SCENARIO.name)
                            and cl.messages(PLANNED_PATH))
            # the per-tick messages went out before it subscribed: none of them
            client.wait_for(lambda cl: all(live.subscribers(t) == 1 for t in conns))
        assert [(e["logTime"], payload(e)) for e in client.messages(c.SCENARIO.name)] == [scn]
        assert len(client.messages(PLANNED_PATH)) == 1
        assert client.messages(c.JOINT_STATES.name) == []
        text = client.messages(c.SCENARIO.name)[0]["decoded"]["data"]
    stamps, _ = planned_points(text)
    pose0 = client.messages(PLANNED_PATH)[0]["decoded"]["poses"][0]["header"]["stamp"]
    assert pose0["sec"] * 1_000_000_000 + pose0["nanosec"] == stamps[0] == scn[0]


def test_a_scenario_that_cannot_be_planned_gives_a_warning_status_and_no_path():
    with LiveServer(port=0) as live, FoxgloveClient(live.url) as client:
        client.wait_for(lambda cl: cl.of("serverInfo"))
        live.channel(c.SCENARIO.name, "std_msgs/msg/String", definition("std_msgs/msg/String"))
        client.wait_for(lambda cl: live.subscribers(c.SCENARIO.name) == 1)
        live.publish(c.SCENARIO.name, 1_000_000_000,
                     wire.string_message("rate_hz: 1000\npath: {type: spiral}\n"))
        client.wait_for(lambda cl: cl.of("status"))
        (status,) = client.of("status")
        assert status["level"] == 1 and status["message"].startswith("no planned path: ")
        assert "spiral" in live.plan_error and live.planned_paths == 0
        assert PLANNED_PATH not in live.topics


def test_channels_are_declared_once_per_topic_and_published_only_when_declared():
    with LiveServer(port=0) as live:
        d = definition(c.CONTOUR_ERROR.msgtype)
        live.channel(c.CONTOUR_ERROR.name, c.CONTOUR_ERROR.msgtype, d)
        live.channel(c.CONTOUR_ERROR.name, c.CONTOUR_ERROR.msgtype, d)  # the same: no-op
        assert live.topics == {c.CONTOUR_ERROR.name: c.CONTOUR_ERROR.msgtype}
        with pytest.raises(ValueError, match="declared as mill_msgs/msg/ContourError"):
            live.channel(c.CONTOUR_ERROR.name, "std_msgs/msg/String", "string data\n")
        with pytest.raises(KeyError):
            live.publish(c.SETPOINT.name, 1, b"\x00\x01\x00\x00")


def test_bad_addresses_are_one_line_errors():
    for host, port in (("", 8765), ("two words", 8765), ("127.0.0.1", 65536),
                       ("127.0.0.1", -1), ("127.0.0.1", True)):
        with pytest.raises(ValueError, match=r"^live (host|port): expected"):
            LiveServer(host, port)
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        with pytest.raises(LiveServerError) as err:
            LiveServer("127.0.0.1", port)
    msg = str(err.value)
    assert msg == (f"cannot serve the live view on 127.0.0.1:{port}: Address already in use "
                   "(os error 98)")
    with LiveServer("localhost", 0) as live:
        assert live.url == f"ws://localhost:{live.port}" and live.port > 0
