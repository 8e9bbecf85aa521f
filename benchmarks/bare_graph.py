"""Bare rclpy baseline of the lockstep graph: the project's topology with trivial laws.

The same nodes, topics, message types and QoS as the project's graph (plant, trajectory,
contour, three axis controllers, recorder), with nothing but the plumbing left:

- plant: publishes /clock, /mill/disturbance, /mill/true_position and /joint_states for
  tick k; steps to k+1 when the three commands stamped t_k have arrived (the lockstep rule);
  it subscribes to /mill/setpoint too (the project's plant does, for its safety check);
- trajectory: echoes a fixed /mill/setpoint stamped like each /joint_states;
- contour and axis controllers: when y_k and r_k (matched by stamp) are both in, publish a
  constant ContourError / AxisCommand stamped t_k;
- counter (in place of the recorder): KEEP_ALL raw subscriptions to the 8 per-tick topics,
  counting; it exits when it holds `--ticks` on each.

The nodes' inputs are typed subscriptions (rclpy deserialises every message), or with
`--raw` raw ones decoded by the fixed layouts (`mill_common.wire` unpackers of the fields the
project's node of that role reads: the plant the commands and the setpoint position, the
trajectory the measurement's stamp, the contour the positions and the tangent, an axis the
positions, velocity and acceleration): the way the project's nodes read their inputs.

EventsExecutor, spun the way `mill_ros.spin.run_nodes` spins it. The plant waits for
the same publisher/subscriber counts as the project's plant before tick 0 and writes
{"ticks", "first_s", "last_s"} (monotonic time of the first sample and of the last command)
to --result; it spins on, as the project's plant does, until stopped (SIGINT). In one
process (composed) the counter's time of the last message ends the run when the executor
stops before the plant's callback for the last commands (as in the project's timing).

    .venv/bin/python benchmarks/bare_graph.py ROLE --ticks N [--result FILE] [--raw]
    ROLE: plant trajectory contour axis_x axis_y axis_z counter | composed (all 7, one process)
          | manager (alone: the controller-manager mode's publishing)
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time
from functools import partial
from typing import Any

import rclpy
from geometry_msgs.msg import PointStamped, Vector3Stamped
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool

from mill_common import contract as c
from mill_common.wire import layouts, stamp_of
from mill_msgs.msg import AxisCommand, ContourError, Setpoint
from mill_ros.qos import LATCHED_QOS, RECORDER_QOS, TICK_QOS

ROLES = ("plant", "trajectory", "contour", "axis_x", "axis_y", "axis_z", "counter")
T0_NS = c.DEFAULT_T0_NS
PERIOD_NS = c.period_ns(1000.0)
_TYPES = {"sensor_msgs/msg/JointState": JointState, "mill_msgs/msg/Setpoint": Setpoint,
          "mill_msgs/msg/ContourError": ContourError, "mill_msgs/msg/AxisCommand": AxisCommand,
          "geometry_msgs/msg/Vector3Stamped": Vector3Stamped,
          "geometry_msgs/msg/PointStamped": PointStamped}
RAW = {"inputs": False}  # --raw: the nodes' inputs are raw subscriptions


def subscribe(node: Node, topic: c.Topic, callback, fields: tuple[str, ...] | None = None):
    """An input of `node` on `topic` (TICK_QOS); `callback(t_ns)` gets the header stamp.
    Typed: rclpy deserialises the whole message; raw (`--raw`): the fixed-layout decode of
    `fields` (None: the stamp only), as the project's node of that role decodes it."""
    msgtype = _TYPES[topic.msgtype]
    if not RAW["inputs"]:
        return node.create_subscription(msgtype, topic.name, lambda m: callback(_stamp(m)),
                                        TICK_QOS)
    unpack = layouts()[topic.name].unpacker(*fields) if fields is not None else None

    def on_raw(data: Any) -> None:  # a raw subscription hands the serialized bytes
        callback(stamp_of(data) if unpack is None else unpack(data)[0])

    return node.create_subscription(msgtype, topic.name, on_raw, TICK_QOS, raw=True)


def _stamp(msg) -> int:
    s = msg.header.stamp
    return s.sec * 1_000_000_000 + s.nanosec


def _set_stamp(msg, t_ns: int) -> None:
    msg.header.stamp.sec = t_ns // 1_000_000_000
    msg.header.stamp.nanosec = t_ns % 1_000_000_000


class Plant(Node):
    def __init__(self, n: int, result: str | None) -> None:
        super().__init__("plant_sim")
        self.n, self.result = n, result
        self.k = 0
        self.done = False
        self.first_s = self.last_s = 0.0
        self.cmd = dict.fromkeys(c.AXES, -1)
        self.pub_clock = self.create_publisher(Clock, c.CLOCK.name, 10)
        self.pub_js = self.create_publisher(JointState, c.JOINT_STATES.name, TICK_QOS)
        self.pub_dist = self.create_publisher(Vector3Stamped, c.DISTURBANCE.name, TICK_QOS)
        self.pub_true = self.create_publisher(PointStamped, c.TRUE_POSITION.name, TICK_QOS)
        self.m_clock = Clock()
        self.m_js = JointState(name=list(c.AXES), position=[0.0, 0.0, 0.0])
        self.m_js.header.frame_id = c.FRAME_ID
        self.m_dist = Vector3Stamped()
        self.m_true = PointStamped()
        for a in c.AXES:
            subscribe(self, c.COMMANDS[a], lambda t, a=a: self.on_command(a, t),
                      ("effort", "saturated"))
        subscribe(self, c.SETPOINT, self.on_setpoint, ("position",))
        self.last_sp = -1
        self.counter_ready = False  # the same handshake as the project's recorder
        self.create_subscription(Bool, c.RECORDER_READY.name, self.on_ready, LATCHED_QOS)
        self.graph_timer = self.create_timer(0.01, self.check_graph)

    def on_ready(self, msg: Bool) -> None:
        self.counter_ready = self.counter_ready or msg.data

    def check_graph(self) -> None:
        req = {c.JOINT_STATES.name: (1, 6), c.SETPOINT.name: (1, 6),
               c.CONTOUR_ERROR.name: (1, 1), c.DISTURBANCE.name: (1, 1),
               c.TRUE_POSITION.name: (1, 1)}
        for a in c.AXES:
            req[c.COMMANDS[a].name] = (1, 2)
        for topic, (pubs, subs) in req.items():
            if self.count_publishers(topic) < pubs or self.count_subscribers(topic) < subs:
                return
        if not self.counter_ready:
            return
        self.graph_timer.cancel()
        self.destroy_timer(self.graph_timer)
        self.first_s = time.monotonic()
        self.sample()

    def write(self, last_s: float) -> None:
        if self.result:
            tmp = f"{self.result}.part"
            with open(tmp, "w") as fh:
                json.dump({"ticks": self.n, "first_s": self.first_s, "last_s": last_s}, fh)
            os.replace(tmp, self.result)

    def sample(self) -> None:
        if self.k >= self.n:
            self.last_s = time.monotonic()
            self.done = True
            self.write(self.last_s)
            return
        t = T0_NS + self.k * PERIOD_NS
        self.m_clock.clock.sec, self.m_clock.clock.nanosec = divmod(t, 1_000_000_000)
        self.pub_clock.publish(self.m_clock)
        for m in (self.m_dist, self.m_true):
            _set_stamp(m, t)
        self.pub_dist.publish(self.m_dist)
        self.pub_true.publish(self.m_true)
        _set_stamp(self.m_js, t)
        self.pub_js.publish(self.m_js)

    def on_command(self, axis: str, t_ns: int) -> None:
        self.cmd[axis] = t_ns
        tk = T0_NS + self.k * PERIOD_NS
        if not self.done and all(v == tk for v in self.cmd.values()):
            self.k += 1
            self.sample()

    def on_setpoint(self, t_ns: int) -> None:
        self.last_sp = t_ns


class Trajectory(Node):
    def __init__(self) -> None:
        super().__init__("trajectory")
        self.pub = self.create_publisher(Setpoint, c.SETPOINT.name, TICK_QOS)
        self.msg = Setpoint()
        self.msg.header.frame_id = c.FRAME_ID
        self.msg.tangent.x = 1.0
        subscribe(self, c.JOINT_STATES, self.on_js)

    def on_js(self, t_ns: int) -> None:
        _set_stamp(self.msg, t_ns)
        self.pub.publish(self.msg)


class Joined(Node):
    """Publishes a constant message stamped t_k once y_k and r_k are both in."""

    def __init__(self, name: str, msgtype: type, topic: str,
                 setpoint_fields: tuple[str, ...]) -> None:
        super().__init__(name)
        self.pub = self.create_publisher(msgtype, topic, TICK_QOS)
        self.msg = msgtype()
        self.msg.header.frame_id = c.FRAME_ID
        self.y = self.r = self.last = -1
        subscribe(self, c.JOINT_STATES, self.on_y, ("position",))
        subscribe(self, c.SETPOINT, self.on_r, setpoint_fields)

    def on_y(self, t_ns: int) -> None:
        self.y = t_ns
        self.check()

    def on_r(self, t_ns: int) -> None:
        self.r = t_ns
        self.check()

    def check(self) -> None:
        t = self.y
        if t == self.r and t > self.last:
            self.last = t
            _set_stamp(self.msg, t)
            self.pub.publish(self.msg)


def axis_node(axis: str) -> Joined:
    node = Joined(f"hinf_axis_{axis}", AxisCommand, c.COMMANDS[axis].name,
                  ("position", "velocity", "acceleration"))
    node.msg.effort = 0.5
    return node


class Counter(Node):
    def __init__(self, n: int) -> None:
        super().__init__("recorder")
        self.n = n
        self.topics = [t.name for t in c.tick_topics(False, True)]
        self.counts = dict.fromkeys(self.topics, 0)
        self.done = False
        self.done_s = 0.0
        self.subs = []
        for topic in c.tick_topics(False, True):
            self.subs.append(self.create_subscription(
                _TYPES[topic.msgtype], topic.name,
                partial(self.on_raw, topic.name), RECORDER_QOS, raw=True))
        self.ready_pub = self.create_publisher(Bool, c.RECORDER_READY.name, LATCHED_QOS)
        self.ready_timer = self.create_timer(0.02, self.check_ready)

    def check_ready(self) -> None:
        if all(s.get_publisher_count() > 0 for s in self.subs):
            self.ready_pub.publish(Bool(data=True))
            self.ready_timer.cancel()

    def on_raw(self, topic: str, data: bytes) -> None:
        self.counts[topic] += 1
        if self.counts[topic] >= self.n and all(v >= self.n for v in self.counts.values()):
            self.done = True
            self.done_s = time.monotonic()


class BareManager(Node):
    """The manager mode's plumbing: n ticks of the 8 per-tick topics and /clock published
    raw back to back (fixed payloads, stamp per tick), in a thread, with no recorder (the
    project's manager records in its own process); writes the timing (with the process CPU
    per tick) to --result and ends the run."""

    def __init__(self, n: int, result: str | None) -> None:
        super().__init__("manager")
        import threading

        from mill_common.wire import layouts

        self.n, self.result = n, result
        self.done = False
        self.done_s = 0.0  # monotonic time of the last publish
        topics = c.tick_topics(False, True)
        self.pubs = [(self.create_publisher(_TYPES[t.msgtype], t.name, TICK_QOS),
                      layouts()[t.name].packer(),
                      sum(f[1] for f in layouts()[t.name].fields.values()))
                     for t in topics]
        self.pub_clock = self.create_publisher(Clock, c.CLOCK.name, 10)
        self.thread = threading.Thread(target=self.run, daemon=True)
        self.timer = self.create_timer(0.02, self.start)

    def start(self) -> None:
        self.timer.cancel()
        self.thread.start()

    def run(self) -> None:
        import struct

        clock = struct.Struct("<4siI")
        cpu0 = time.process_time()
        first = time.monotonic()
        for k in range(self.n):
            t = T0_NS + k * PERIOD_NS
            self.pub_clock.publish(clock.pack(b"\x00\x01\x00\x00", t // 1_000_000_000,
                                              t % 1_000_000_000))
            for pub, pack, nvals in self.pubs:
                pub.publish(pack(t, *([0.0] * nvals)))
        last = self.done_s = time.monotonic()
        if self.result:
            with open(self.result, "w") as fh:
                json.dump({"ticks": self.n, "first_s": first, "last_s": last,
                           "cpu_s_per_tick": (time.process_time() - cpu0) / self.n}, fh)
        self.done = True


def build(role: str, n: int, result: str | None) -> Node:
    if role == "manager":
        return BareManager(n, result)
    if role == "plant":
        return Plant(n, result)
    if role == "trajectory":
        return Trajectory()
    if role == "contour":
        return Joined("contour_error", ContourError, c.CONTOUR_ERROR.name,
                      ("position", "tangent"))
    if role.startswith("axis_"):
        return axis_node(role[-1])
    return Counter(n)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("role", choices=(*ROLES, "composed", "manager"))
    ap.add_argument("--ticks", type=int, required=True)
    ap.add_argument("--result", help="plant: write the timing JSON here")
    ap.add_argument("--raw", action="store_true",
                    help="raw input subscriptions with fixed-layout decodes (as the project)")
    args = ap.parse_args()
    RAW["inputs"] = args.raw
    rclpy.init(args=[], signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    stop = {"flag": False}

    def on_signal(signum, frame):
        stop["flag"] = True

    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, on_signal)
    roles = ROLES if args.role == "composed" else (args.role,)
    nodes = [build(r, args.ticks, args.result) for r in roles]
    # Like the project's graph, only the recorder's stand-in ends the run: the plant goes on
    # spinning (a writer that leaves early would take unread samples with it).
    finishers = [n for n in nodes if isinstance(n, Counter | BareManager)]
    executor = EventsExecutor()
    for n in nodes:
        executor.add_node(n)
    try:
        while not stop["flag"] and rclpy.ok() and not (
                finishers and all(n.done for n in finishers)):
            executor.spin_once(timeout_sec=0.05)
        plant = next((n for n in nodes if isinstance(n, Plant)), None)
        if args.role == "composed" and plant is not None and not plant.done:
            # the loop stops when the counter holds every tick, which can be just before
            # the plant's callback for the last commands: the counter's time ends it then
            plant.write(finishers[0].done_s)
    finally:
        for n in nodes:
            executor.remove_node(n)
            n.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
