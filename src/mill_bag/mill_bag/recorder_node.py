"""`recorder` node: every contract topic into a rosbag2 MCAP directory, nothing lost.

Subscribes with KEEP_ALL (reliable, transient local) and `raw=True`: the serialized CDR is
written as received, with the header stamp as log time (the scenario string, which has no
header, at t0). The bag is flushed to disk at least every half second (see `recording`), so
after a SIGKILL `millctl recover` loses at most that; SIGINT closes a complete bag. With
`expected_ticks` > 0 the node closes the bag and exits once it holds that many messages on
every per-tick topic: the lockstep runner's drain condition. In real time a late command can
be dropped by design (the plant held the previous one), so with `drain_s` > 0 the node
finishes `drain_s` seconds after it holds `expected_ticks` measurements.
"""

from __future__ import annotations

import contextlib
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import NoReturn

from rclpy.node import Node

from mill_bag.bagio import wire_form
from mill_bag.bagqos import discovered_qos
from mill_bag.bagread import cdr_strings
from mill_bag.node_params import RECORDER
from mill_bag.recording import BagRecorder, fault_line, stamp_of_cdr
from mill_common import contract as c
from mill_ros import messages as rm
from mill_ros import qos
from mill_ros.params import ParameterError, declare
from mill_ros.spin import exit_now, run_nodes


class RecorderNode(Node):
    def __init__(self, name: str = "recorder", **kw) -> None:
        super().__init__(name, **kw)
        v = declare(self, RECORDER)
        out = v["output"]
        if not out:
            raise ParameterError("parameter output: a bag directory is required")
        if Path(out).exists():
            raise ParameterError(f"parameter output: {out} exists, refusing to overwrite")
        cross, simulated = v["cross_coupled"], v["simulated"]
        self.expected, self.t0_ns, self.drain_s = v["expected_ticks"], v["t0_ns"], v["drain_s"]
        self.tick_topics = [t.name for t in c.tick_topics(cross, simulated)]
        self._tick_set = frozenset(self.tick_topics)
        self._complete = 0  # tick topics that hold expected_ticks messages
        self._progress_every = max(1, self.expected // 10)
        # progress(k, n) when composed into the runner's process, else progress log lines
        self.progress: Callable[[int, int], None] | None = None
        self._drain_until: float | None = None
        topics = c.tick_topics(cross, simulated) + [c.SCENARIO, c.FAULT, c.ESTOP,
                                                    c.DIAGNOSTICS]
        self._last_t = self.t0_ns  # newest stamp recorded: the log time of /diagnostics
        # a topic enters the bag with its first message, with the QoS its publishers offer
        # (as rosbag2 records it); topics without messages enter at the close
        self._topics = {t.name: t for t in topics}
        self.error = ""  # why the recording failed (a write error), "" = it did not
        try:
            self.bag = BagRecorder(out)
        except OSError as exc:
            raise ParameterError(f"parameter output: cannot write {out}: "
                                    f"{exc.strerror or exc}") from None
        self.finished = False
        self.get_logger().info(f"recording into {out}: "
                               + (f"{self.expected} ticks" if self.expected else "until stopped")
                               + (", cross-coupled" if cross else "")
                               + (", simulation topics" if simulated else ""))
        self._subs = []
        for topic in topics:
            stamped = topic.name not in (c.SCENARIO.name, c.ESTOP.name)
            latched = topic is c.SCENARIO  # published once, maybe before this matched
            self._subs.append((topic, self.create_subscription(
                rm.msg_type(topic), topic.node_name, self._raw_callback(topic.name, stamped),
                qos.LATCHED_RECORDER_QOS if latched else qos.RECORDER_QOS, raw=True)))
        self.create_timer(0.2, self._flush_if_due)
        self._ready_pub = self.create_publisher(rm.msg_type(c.RECORDER_READY),
                                                c.RECORDER_READY.node_name, qos.LATCHED_QOS)
        self._required = {t.name for t in c.tick_topics(cross, simulated)} | {c.SCENARIO.name}
        self._ready_timer = self.create_timer(0.02, self._check_ready)

    def _raw_callback(self, topic: str, stamped: bool) -> Callable[[bytes], None]:
        return lambda data: self.on_raw(topic, data, stamped)

    def _check_ready(self) -> None:
        """Announce readiness once every per-tick topic's subscription is matched."""
        if all(sub.get_publisher_count() > 0 for t, sub in self._subs
               if t.name in self._required):
            self._ready_pub.publish(rm.MSG_TYPES["std_msgs/msg/Bool"](data=True))
            self._ready_timer.cancel()

    def _add_topic(self, name: str) -> None:
        """Register `name` with the offered QoS of its publishers, as discovered."""
        try:
            infos = self.get_publishers_info_by_topic(c.node_name_of(name))
        except Exception:  # the context is already shut down (closing after SIGINT)
            infos = []
        offered = [discovered_qos(i.qos_profile) for i in infos]
        self.bag.add_topic(name, self._topics[name].msgtype, offered_qos=offered)

    def _close_bag(self) -> None:
        for name in self._topics:
            if name not in self.bag.counts:
                self._add_topic(name)
        self.bag.close()

    def _flush_if_due(self) -> None:
        if self.finished:
            return
        try:
            self.bag.flush_if_due()
        except OSError as exc:
            self._fail(exc)

    def _fail(self, exc: OSError) -> None:
        """A full or read-only file system: one error line, then the node stops."""
        self.error = f"cannot write {self.bag.path}: {exc.strerror or exc}"
        print(f"recorder: error: {self.error}", file=sys.stderr, flush=True)
        self.finished = True
        with contextlib.suppress(OSError):
            self.bag.close()

    def _announce_fault(self, data: bytes) -> None:
        """One log line per recorded fault: the runner ends a run whose node died on it."""
        axis, code, detail = cdr_strings(bytes(data), 3, True)
        self.get_logger().warning(fault_line(code, axis, stamp_of_cdr(data), detail))

    def on_raw(self, topic: str, data: bytes, stamped: bool) -> None:
        if self.finished:
            return
        try:
            if topic not in self.bag.counts:
                self._add_topic(topic)
            if topic == c.DIAGNOSTICS.name:  # stamped on the node's clock (wall time)
                t = self._last_t
            elif stamped:
                t = stamp_of_cdr(data)
                self._last_t = max(self._last_t, t)
            else:
                t = self.t0_ns
            self.bag.write(topic, t, wire_form(data))
        except OSError as exc:
            self._fail(exc)
            return
        if topic == c.FAULT.name:
            self._announce_fault(data)
        if not self.expected:
            return
        n = self.bag.counts[topic]
        if n != self.expected or topic not in self._tick_set:
            if topic == c.JOINT_STATES.name and n % self._progress_every == 0:
                if self.progress is not None:  # in the runner's process: shown directly
                    self.progress(n, self.expected)
                else:  # a line the runner relays (mill_graph.graph reads the log)
                    self.get_logger().info(f"progress {n}/{self.expected} ticks")
            return
        # this topic has just reached the expected count (checked once per topic, not per
        # message: this callback runs ten times per tick)
        self._complete += 1
        if self._complete == len(self._tick_set):
            self._finish()
        elif self.drain_s and topic == c.JOINT_STATES.name:
            self._drain_until = time.monotonic() + self.drain_s
            self.create_timer(0.05, self._check_drain)

    def _check_drain(self) -> None:
        due = self._drain_until is not None and time.monotonic() >= self._drain_until
        if due and not self.finished:
            self._finish()

    def _finish(self) -> None:
        try:
            self._close_bag()
        except OSError as exc:
            self._fail(exc)
            return
        self.finished = True
        short = {t: n for t, n in self.bag.counts.items()
                 if t in self.tick_topics and n < self.expected}
        self.get_logger().info(f"recorded {self.expected} ticks; bag closed"
                               + (f" (late commands dropped: {short})" if short else ""))

    def on_shutdown(self) -> None:
        if not self.finished:
            try:
                self._close_bag()
            except OSError as exc:
                self._fail(exc)
            self.finished = True


def main() -> NoReturn:
    holder: list[RecorderNode] = []

    def factory() -> RecorderNode:
        holder.append(RecorderNode())
        return holder[0]

    status = run_nodes([factory], until=lambda: bool(holder) and holder[0].finished,
                          args=sys.argv)
    # the bag is closed: end without the interpreter's finalization (mill_ros.spin.exit_now)
    exit_now(status or (1 if holder and holder[0].error else 0))
