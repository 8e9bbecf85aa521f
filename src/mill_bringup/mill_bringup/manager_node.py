"""`manager` node: the whole control loop in one node, as ros2_control's controller manager.

One node steps the scenario's closed loop itself (`closed_loop.ClosedLoop`: the same
objects, in the same order, as the offline loop) and publishes every contract topic
(/clock, /joint_states, /mill/setpoint, /mill/contour_error, [/mill/cc_correction], the
three commands, /mill/disturbance, /mill/true_position, /mill/fault, /mill/scenario) for
the recorder and for viewers. Nothing of the loop crosses DDS, so a tick costs the loop's
arithmetic plus ten publishes; the messages are serialized by the fixed layouts
(`mill_common.wire`) and published raw, the bytes every other mode records.

- Lockstep (default): ticks run back to back once the recorder is ready; every `ack_every`
  ticks the node waits until the recorder has acknowledged everything published (the
  publishers keep the last 1000 samples), so nothing is dropped and the bag equals the
  offline bag (tested).
- Real time (`realtime: true`): tick k runs at the start of its slot t_start + k/rate on a
  monotonic deadline; a tick that does not start within its slot is a deadline miss (the
  slots it overslept are skipped and counted too). `stats_file` gets the figures
  (`deadline_misses` per axis, `latency_p50_s`/`latency_p99_s`: slot start to published
  commands, and the CPU time per tick).

The loop runs in its own thread; the executor serves discovery and the recorder's ready flag.
"""

from __future__ import annotations

import json
import struct
import sys
import threading
import time

from rclpy.node import Node

from mill_bringup.closed_loop import ClosedLoop, Tick
from mill_bringup.node_params import MANAGER
from mill_bringup.scenario import parse_scenario, scenario_name_of_text
from mill_common import contract as c
from mill_common.config import ConfigError
from mill_common.wire import fault_message, layouts, string_message
from mill_ros import messages as rm
from mill_ros import qos
from mill_ros.params import ParameterError, declare
from mill_ros.spin import main_for

__all__ = ["ManagerNode", "main"]

_CLOCK = struct.Struct("<4siI")


class ManagerNode(Node):
    def __init__(self, name: str = "manager", **kw) -> None:
        super().__init__(name, **kw)
        v = declare(self, MANAGER)
        text, self.realtime = v["scenario_text"], v["realtime"]
        self.expect_recorder, self.ack_every = v["expect_recorder"], v["ack_every"]
        self.stats_file = v["stats_file"]
        if not text:
            raise ParameterError("parameter scenario_text: a scenario is required")
        try:
            self.scn = parse_scenario(text, scenario_name_of_text(text, "scenario"))
        except ConfigError as exc:
            raise ParameterError(f"parameter scenario_text: {exc}") from None
        self.text = text
        self.loop = ClosedLoop(self.scn)
        self.finished = False
        self.ready = not self.expect_recorder
        self.figures: dict = {}
        self._ack_wait_s = 0.0  # lockstep: time spent waiting for the recorder (s)
        mk = self.create_publisher
        tick_topics = c.tick_topics(self.scn.cross_coupled)
        self._tick_pubs = {t.name: mk(rm.msg_type(t), t.node_name, qos.TICK_QOS)
                           for t in tick_topics}
        self._pub_clock = mk(rm.msg_type(c.CLOCK), c.CLOCK.node_name, 10)  # as the plant: volatile
        self._pub_fault = mk(rm.msg_type(c.FAULT), c.FAULT.node_name, qos.LATCHED_QOS)
        self._pub_scenario = mk(rm.msg_type(c.SCENARIO), c.SCENARIO.node_name,
                                 qos.LATCHED_QOS)
        self._packers = {t.name: layouts()[t.name].packer() for t in tick_topics}
        self._estop_wanted = False  # the e-stop input as last received
        self._estop_applied = False
        # the e-stop from any publisher (volatile), and a latched one set before this started
        self.create_subscription(rm.msg_type(c.ESTOP), c.ESTOP.node_name, self._on_estop,
                                 qos.EVENT_INPUT_QOS)
        self.create_subscription(rm.msg_type(c.ESTOP), c.ESTOP.node_name, self._on_estop,
                                 qos.LATCHED_QOS)
        self.create_subscription(rm.msg_type(c.RECORDER_READY), c.RECORDER_READY.node_name,
                                 self._on_ready, qos.LATCHED_QOS)
        self._loop_thread = threading.Thread(target=self._run, name="manager-loop", daemon=True)
        self._halt = threading.Event()
        self._loop_started = threading.Event()
        self.create_timer(0.02, self._start_when_ready)

    def _on_ready(self, msg) -> None:
        if msg.data:
            self.ready = True

    def _on_estop(self, msg) -> None:
        """The e-stop (latched): applied by the loop thread before its next tick."""
        self._estop_wanted = bool(msg.data)

    def _start_when_ready(self) -> None:
        if self.ready and not self._loop_started.is_set():
            self._loop_started.set()
            self._pub_scenario.publish(string_message(self.text))
            self._loop_thread.start()

    # -- one tick -----------------------------------------------------------------------
    def _publish(self, tick: Tick) -> None:
        t = tick.t_ns
        pubs, pack = self._tick_pubs, self._packers
        self._pub_clock.publish(_CLOCK.pack(b"\x00\x01\x00\x00", *c.split_stamp(t)))
        if tick.true is not None:
            pubs[c.DISTURBANCE.name].publish(pack[c.DISTURBANCE.name](t, *tick.disturbance))
            pubs[c.TRUE_POSITION.name].publish(pack[c.TRUE_POSITION.name](t, *tick.true))
        pubs[c.JOINT_STATES.name].publish(pack[c.JOINT_STATES.name](t, *tick.measured))
        pos, vel, acc, tan = tick.setpoint
        pubs[c.SETPOINT.name].publish(pack[c.SETPOINT.name](t, *pos, *vel, *acc, *tan))
        pubs[c.CONTOUR_ERROR.name].publish(pack[c.CONTOUR_ERROR.name](
            t, *tick.tracking, *tick.contour, tick.magnitude))
        if tick.cc is not None:
            pubs[c.CC_CORRECTION.name].publish(pack[c.CC_CORRECTION.name](t, *tick.cc))
        for a, (u, sat) in zip(c.AXES, tick.commands):
            name = c.COMMANDS[a].name
            pubs[name].publish(pack[name](t, u, sat))
        for ts, axis, code, detail in tick.faults:
            self._pub_fault.publish(fault_message(ts, axis, code, detail))

    def _wait_acked(self) -> None:
        t0 = time.monotonic()
        for pub in self._tick_pubs.values():
            while not self._halt.is_set() and not pub.wait_for_all_acked(
                    timeout=rclpy_duration(1.0)):
                pass
        self._ack_wait_s += time.monotonic() - t0

    # -- the loop thread ----------------------------------------------------------------
    def _run(self) -> None:
        loop, n = self.loop, self.scn.n_ticks
        cpu0 = time.process_time()
        wall0 = time.monotonic()
        misses = 0
        latencies: list[float] = []
        period = 1.0 / self.scn.rate_hz
        slot0 = time.monotonic() + 0.01
        while not loop.done and not self._halt.is_set():
            k = loop.k
            if self.realtime:
                slot = slot0 + k * period
                now = time.monotonic()
                if now < slot:
                    time.sleep(slot - now)
                    now = time.monotonic()
                late = int((now - slot) / period)
                if late:  # overslept: this tick and the skipped slots missed their deadline
                    misses += 1
            if self._estop_wanted != self._estop_applied:  # as the plant's e-stop input
                self._estop_applied = self._estop_wanted
                for ts, axis, code, detail in loop.estop(self._estop_applied):
                    self._pub_fault.publish(fault_message(ts, axis, code, detail))
            self._publish(loop.step())
            if self.realtime:
                latencies.append(time.monotonic() - slot)
            elif loop.k % self.ack_every == 0:
                self._wait_acked()
            if loop.k % max(1, n // 10) == 0:
                print(f"progress {loop.k}/{n} ticks", file=sys.stderr, flush=True)
        loop_s = time.monotonic() - wall0  # to the last tick, before the final wait
        self._wait_acked()
        cpu = time.process_time() - cpu0
        lat = sorted(latencies)

        def pct(q: float) -> float | None:
            return lat[min(len(lat) - 1, int(q * len(lat)))] if lat else None

        self.figures = {
            "ticks": loop.k, "deadline_misses": {a: misses for a in c.AXES},
            "latency_p50_s": pct(0.5), "latency_p99_s": pct(0.99),
            "cpu_s_per_tick": cpu / max(loop.k, 1),
            "wall_s": time.monotonic() - wall0, "loop_s": loop_s, "ack_wait_s": self._ack_wait_s,
        }
        if self.stats_file:
            with open(self.stats_file, "w", encoding="utf-8") as fh:
                json.dump(self.figures, fh)
        self.get_logger().info(f"ran {loop.k} ticks: {json.dumps(self.figures)}")
        self.finished = True

    def on_shutdown(self) -> None:
        self._halt.set()
        if self._loop_thread.is_alive():
            self._loop_thread.join(timeout=5.0)


def rclpy_duration(seconds: float):
    from rclpy.duration import Duration

    return Duration(seconds=seconds)


def main() -> int:
    return main_for(ManagerNode, "manager")
