"""`millctl run ... --live PORT`: a real-time manager run watched by Foxglove's own protocol
client (under node) while it goes: it gets every contract topic's schema and messages, and
what it decodes equals the bag's messages of the same stamps."""

from __future__ import annotations

import socket
import subprocess
import time

from rosbags.rosbag2 import Reader

from mill_graph.rosenv import executable_path, ros_env
from mill_live.msgdefs import typestore

from .foxglove_client import FoxgloveClient, plain
from .live_scenario import SCENARIO

MILLCTL = str(executable_path("mill_bringup", "millctl"))
TOPICS = ("/joint_states", "/mill/setpoint", "/mill/contour_error", "/mill/x/command",
          "/mill/y/command", "/mill/z/command", "/mill/scenario")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _connect(url: str, run: subprocess.Popen, timeout_s: float = 60) -> FoxgloveClient:
    """A client connected to the run's live view (it comes up once the live node runs)."""
    end = time.monotonic() + timeout_s
    while True:
        client = FoxgloveClient(url)
        try:
            client.wait_for(lambda cl: bool(cl.of("serverInfo")), timeout=2)
            return client
        except AssertionError:
            client.close()
            assert run.poll() is None and time.monotonic() < end, "no live view came up"
            time.sleep(0.2)


def test_a_live_run_is_watched_by_a_foxglove_client(tmp_path, domain_id):
    (tmp_path / "live.yaml").write_text(SCENARIO.replace("duration_s: 0.2", "duration_s: 8"))
    port = _free_port()
    run = subprocess.Popen([MILLCTL, "run", "live.yaml", "--mode", "manager", "--realtime",
                            "--live", str(port), "--no-plots", "--out", "bag",
                            "--domain-id", str(domain_id)], cwd=tmp_path, env=ros_env(),
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        with _connect(f"ws://127.0.0.1:{port}", run) as client:
            client.wait_for(lambda cl: all(cl.messages(t) for t in TOPICS[:-1]), timeout=60)
            out, err = run.communicate(timeout=120)
    finally:
        if run.poll() is None:
            run.kill()
            run.communicate()
    assert run.returncode == 0, err
    assert f"live view on ws://127.0.0.1:{port}" in err
    adv = {e["topic"]: e for e in client.of("advertise")}
    assert set(TOPICS) <= set(adv)
    with Reader(tmp_path / "bag") as bag:
        conns = {c.topic: c for c in bag.connections}
        recorded = {(c.topic, t): bytes(raw) for c, t, raw in bag.messages()}
    ts = typestore()
    for topic in TOPICS:
        assert (adv[topic]["encoding"], adv[topic]["schemaEncoding"],
                adv[topic]["schemaName"]) == ("cdr", "ros2msg", conns[topic].msgtype)
        got = client.messages(topic)
        assert got, topic
        matched = 0
        for e in got:
            raw = recorded.get((topic, e["logTime"]))
            if raw is None:
                continue  # a message of the run the bag does not hold: none expected
            matched += 1
            assert e["error"] is None
            assert e["decoded"] == plain(ts.deserialize_cdr(raw, conns[topic].msgtype)), topic
        assert matched == len(got), topic  # every message the client saw is the bag's
    ticks = len(client.messages("/joint_states"))
    assert ticks > 1000  # the run went on while the client watched (8 s at 1 kHz)
