"""The `live` executable beside a real publisher in its own ROS domain: what the publisher
sends on the contract topics reaches a Foxglove client (Foxglove's ws-protocol client under
node) byte for byte, decoded as published; the scenario is latched and planned; a bad
parameter is one error line and exit status 2."""

from __future__ import annotations

import re
import signal
import socket
import subprocess
import threading
import time

import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from mill_common import contract as c
from mill_common.wire import stamp_of
from mill_graph.rosenv import executable_path, ros_env
from mill_live.planned import PLANNED_PATH, planned_points
from mill_ros import messages as rm
from mill_ros import qos

from .foxglove_client import FoxgloveClient, payload
from .live_scenario import SCENARIO

LIVE = str(executable_path("mill_live", "live"))  # through the ament index, as ros2 run
T0 = 1_000_000_000
PERIOD = 1_000_000  # 1 kHz
TICK_TOPICS = (c.JOINT_STATES, c.CONTOUR_ERROR, c.COMMANDS["x"])


class LiveProcess:
    """`live --ros-args -p port:=0 ...` in `domain_id`; `port` from its log line."""

    def __init__(self, domain_id: int, *params: str) -> None:
        args = [LIVE, "--ros-args", "-p", "port:=0"]
        for p in params:
            args += ["-p", p]
        self.proc = subprocess.Popen(args, env=ros_env(domain_id), stdout=subprocess.DEVNULL,
                                     stderr=subprocess.PIPE, text=True)
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.lines.append(line.rstrip("\n"))

    def url(self, timeout: float = 60.0) -> str:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for line in self.lines:
                m = re.search(r"serving (ws://127\.0\.0\.1:\d+) ", line)
                if m:
                    return m.group(1)
            assert self.proc.poll() is None, "\n".join(self.lines)
            time.sleep(0.05)
        raise AssertionError(f"no serving line in {timeout} s: {self.lines}")

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            return self.proc.wait(timeout=20)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
            self._reader.join(timeout=5)


class Feed(Node):
    """The publisher: the plant's and the controllers' QoS on a few contract topics; and a
    raw subscriber of its own ticks, for the bytes every subscriber gets (CDR alignment
    padding is the publisher's: rclpy's serialize_message leaves other bytes there)."""

    def __init__(self, context) -> None:
        super().__init__("live_feed", context=context)
        self.pubs = {t.name: self.create_publisher(rm.msg_type(t), t.node_name, qos.TICK_QOS)
                     for t in TICK_TOPICS}
        self.raw: dict[str, dict[int, bytes]] = {t.name: {} for t in TICK_TOPICS}
        for t in TICK_TOPICS:
            self.create_subscription(rm.msg_type(t), t.node_name, self._raw_callback(t.name),
                                     qos.INPUT_QOS, raw=True)
        for t in (c.SCENARIO, c.FAULT):
            self.pubs[t.name] = self.create_publisher(rm.msg_type(t), t.node_name,
                                                      qos.LATCHED_QOS)

    def _raw_callback(self, topic: str):
        def on_raw(data: bytes) -> None:
            self.raw[topic][stamp_of(data)] = bytes(data)

        return on_raw

    def tick(self, k: int) -> dict[str, dict]:
        """Publish tick k on the per-tick topics; by topic, the fields of the message (taken
        at once: the message builders reuse their messages)."""
        t = T0 + k * PERIOD
        msgs = {c.JOINT_STATES.name: rm.joint_state(t, [k * 1e-6, -k * 2e-6, 0.5e-6]),
                c.CONTOUR_ERROR.name: rm.contour(t, [k * 1e-7, 2e-7, -3e-7], [1e-8, k * 1e-8,
                                                                          0.0], k * 3e-8),
                c.COMMANDS["x"].name: rm.command(t, 0.01 * k, k % 2 == 1)}
        for name, msg in msgs.items():
            self.pubs[name].publish(msg)
        return {name: _fields(msg) for name, msg in msgs.items()}


def _wait(cond, timeout: float = 30.0, what: str = "") -> None:
    end = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < end, f"not met in {timeout} s: {what}"
        time.sleep(0.02)


def _fields(msg) -> dict:
    """A generated rclpy message as the client's decoded JSON (dicts, lists)."""
    out = {}
    for name in msg.get_fields_and_field_types():
        v = getattr(msg, name)
        if hasattr(v, "get_fields_and_field_types"):
            v = _fields(v)
        elif not isinstance(v, (str, bool, int, float)):
            v = list(v)
        out[name] = v
    return out


def test_the_live_node_forwards_what_a_graph_publishes(ros_context, domain_id):
    live = LiveProcess(domain_id)
    feed = None
    executor = SingleThreadedExecutor(context=ros_context)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    try:
        url = live.url()
        feed = Feed(ros_context)
        executor.add_node(feed)
        spinner.start()
        _wait(lambda: all(p.get_subscription_count() >= 1 for p in feed.pubs.values()),
              what="the live node's subscriptions")
        text = f"# mill scenario: live\n{SCENARIO}"
        feed.pubs[c.SCENARIO.name].publish(rm.string(text))
        with FoxgloveClient(url) as client:
            # latched at both ends: the scenario and its planned path reach a late client
            client.wait_for(lambda cl: cl.messages(c.SCENARIO.name)
                            and cl.messages(PLANNED_PATH))
            # each per-tick topic is declared with its first message: tick again until the
            # client gets one on every topic, then the ticks from there on must all arrive
            k = 0
            while not all(client.messages(t.name) for t in TICK_TOPICS):
                assert k < 600, f"no tick reached the client: {client.events[-3:]}"
                feed.tick(k)
                k += 1
                time.sleep(0.05)
            first = k
            sent = [feed.tick(j) for j in range(first, first + 50)]
            fault = rm.fault(T0 + (first + 49) * PERIOD, "y", "FOLLOWING_ERROR", "live test")
            feed.pubs[c.FAULT.name].publish(fault)
            client.wait_for(lambda cl: cl.messages(c.FAULT.name) and all(
                len(cl.messages(t.name)) >= 50 for t in TICK_TOPICS))
            time.sleep(0.3)  # anything more would arrive now
    finally:
        executor.shutdown()
        if feed is not None:
            feed.destroy_node()
        status = live.stop()
    assert status == 0, "\n".join(live.lines)
    assert client.of("error") == []
    # only the topics that have a publisher are declared, as the bag would hold them
    adv = {e["topic"]: e["schemaName"] for e in client.of("advertise")}
    assert adv == {t.name: t.msgtype for t in (*TICK_TOPICS, c.SCENARIO, c.FAULT)} | {
        PLANNED_PATH: "nav_msgs/msg/Path"}
    (scn,) = client.messages(c.SCENARIO.name)
    assert scn["decoded"] == {"data": text} and scn["logTime"] == T0  # its t0: 1 s
    (path,) = client.messages(PLANNED_PATH)
    assert len(path["decoded"]["poses"]) == len(planned_points(text)[0])
    for topic in (t.name for t in TICK_TOPICS):
        got = [e for e in client.messages(topic) if e["logTime"] >= T0 + first * PERIOD]
        want = [m[topic] for m in sent]
        assert [e["logTime"] for e in got] == [T0 + j * PERIOD
                                               for j in range(first, first + 50)], topic
        for e, fields in zip(got, want):
            # the bytes the test's own subscription got (in one process without the
            # padding to a multiple of 4 bytes that DDS carries between processes)
            raw = feed.raw[topic][e["logTime"]]
            assert payload(e) == raw + b"\0" * (-len(raw) % 4), topic
            assert e["decoded"] == fields, topic
    (f,) = client.messages(c.FAULT.name)
    assert f["logTime"] == T0 + (first + 49) * PERIOD
    assert (f["decoded"]["axis"], f["decoded"]["code"]) == ("y", "FOLLOWING_ERROR")


@pytest.mark.parametrize("param, says", [
    ("port:=70000", "parameter port"),
    ("host:=two words", "parameter host: expected a host name or address"),
    ("host:=''", "parameter host: expected a host name or address"),
])
def test_a_bad_parameter_is_one_error_line_and_status_2(domain_id, param, says):
    res = subprocess.run([LIVE, "--ros-args", "-p", param], env=ros_env(domain_id),
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("live: error: ") and says in lines[0], lines


def test_a_port_in_use_is_one_error_line_and_status_2(domain_id):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        res = subprocess.run([LIVE, "--ros-args", "-p", f"port:={port}"],
                             env=ros_env(domain_id), capture_output=True, text=True,
                             timeout=60)
    assert res.returncode == 2, res.stderr
    assert res.stderr.strip() == (
        f"live: error: parameters host/port: cannot serve the live view on 127.0.0.1:{port}: "
        "Address already in use (os error 98)")
