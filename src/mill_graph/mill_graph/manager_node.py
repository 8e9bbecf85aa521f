"""`manager` node: the whole control loop in one node, as ros2_control's controller manager.

One node steps the scenario's closed loop itself (`closed_loop.ClosedLoop`: the same
objects, in the same order, as the offline loop) and publishes every contract topic
(/clock, /joint_states, /mill/setpoint, /mill/contour_error, [/mill/cc_correction], the
three commands, /mill/disturbance, /mill/true_position, /mill/fault, /mill/scenario) for
the recorder and for viewers. Nothing of the loop crosses DDS, so a tick costs the loop's
arithmetic plus ten publishes; the messages are serialized by the fixed layouts
(`mill_common.wire`) and published raw, the bytes every other mode records.

- Recording: with `output` set (what `millctl run --mode manager` does) the node writes the
  bag itself, in the loop's thread, from the bytes it publishes (`loop_recorder`: no DDS hop,
  the recorder node's writer and durability), and exits once the bag is closed; the topics
  still go out on DDS for viewers and other recorders. Without `output` a recorder node
  records it (`expect_recorder`: wait for its ready flag, then for its acknowledgements
  every `ack_every` ticks, since the publishers keep the last 1000 samples).
- The machine side: the scenario's simulator in-process (`backend: sim`), or any
  `mill_plant.backends.Backend` (`backend: udp`: the DAQ at `address`, a real machine's or
  the DAQ emulator process), opened when the node is made (configure: a backend that does
  not open is a parameter error, one line) and enabled as the driver's activate enables it;
  the same safety supervisor (`MachineSide`) as plant_sim and axis_driver, and a lost link
  is a BACKEND fault: published, recorded, the run ends. At the end the machine is put in its
  safe state (amplifiers disabled, brake engaged) and the backend closed.
- Lockstep (default): ticks run back to back; the bag equals the offline bag (tested), and
  so does one through the DAQ emulator.
- Real time (`realtime: true`): tick k runs at the start of its slot t_start + k/rate on a
  monotonic deadline; a tick that does not start within its slot is a deadline miss. The
  loop thread (and the backend's own threads, which receive the DAQ's replies) runs
  SCHED_FIFO at `rt_priority` when the OS permits it (else at normal priority; the stats
  say which), with the garbage collector's existing objects frozen (`gc.freeze`), and
  publishes the commands first. `stats_file` gets the figures (`deadline_misses` per axis,
  `latency_p50_s`/`latency_p99_s`: slot start to published commands, `worst_gap_s`: the
  longest time between two ticks' commands written to the machine (1/rate when every tick
  is on time), the CPU time per tick, `scheduler`, `faults`, `safe_state`, and the
  backend's `link` figures: the DAQ's exchange round trip p50/p99/max).

The loop runs in its own thread; the executor serves discovery and the recorder's ready flag.
"""

from __future__ import annotations

import json
import struct
import sys
import threading
import time
from functools import partial
from pathlib import Path
from typing import NoReturn

from rclpy.node import Node

from mill_bag.loop_recorder import LoopRecorder
from mill_bag.recording import fault_line
from mill_common import contract as c
from mill_common.config import ConfigError
from mill_common.console import finite_or_none
from mill_common.latency import Histogram
from mill_common.wire import fault_message, layouts, string_message
from mill_graph.node_params import MANAGER
from mill_graph.rtsched import fifo, fifo_thread
from mill_plant.backends import Backend, BackendError, make_backend
from mill_plant.disturbance import REALTIME_CHUNK_TICKS
from mill_plant.node_params import backend_kwargs
from mill_plant.safety import safe_state
from mill_ros import messages as rm
from mill_ros import qos
from mill_ros.params import ParameterError, declare
from mill_ros.spin import exit_now, run_nodes
from mill_sim.closed_loop import ClosedLoop, MachineLost, Tick
from mill_sim.scenario import parse_scenario, scenario_name_of_text

__all__ = ["ManagerNode", "main"]

_CLOCK = struct.Struct("<4siI")


class ManagerNode(Node):
    def __init__(self, name: str = "manager", **kw) -> None:
        super().__init__(name, **kw)
        v = declare(self, MANAGER)
        text, self.realtime = v["scenario_text"], v["realtime"]
        self.expect_recorder, self.ack_every = v["expect_recorder"], v["ack_every"]
        self.stats_file = v["stats_file"]
        out, self.rt_priority = v["output"], v["rt_priority"]
        if not text:
            raise ParameterError("parameter scenario_text: a scenario is required")
        try:
            self.scn = parse_scenario(text, scenario_name_of_text(text, "scenario"))
        except ConfigError as exc:
            raise ParameterError(f"parameter scenario_text: {exc}") from None
        if out and Path(out).exists():
            raise ParameterError(f"parameter output: {out} exists, refusing to overwrite")
        self.text = text
        self.backend_name = v["backend"]
        self.loop = self._make_loop(v)
        self._released = False  # the machine put safe and the backend closed
        self.finished = False
        self.error = ""  # why the recording failed (a write error), "" = it did not
        self.ready = not self.expect_recorder
        self.figures: dict = {}
        self._ack_wait_s = 0.0  # lockstep: time spent waiting for the recorder (s)
        self._commands_out = 0.0  # monotonic time the last tick's commands were published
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
        self._estop_inputs: list[bytes] = []  # received, for the bag (list.append: atomic)
        # the e-stop from any publisher (volatile), and a latched one set before this started
        # (the volatile one matches every publisher: its messages go into the bag, as the
        # recorder node's volatile subscription records them)
        for profile, record in ((qos.EVENT_INPUT_QOS, True), (qos.LATCHED_QOS, False)):
            self.create_subscription(rm.msg_type(c.ESTOP), c.ESTOP.node_name,
                                     partial(self._on_estop, record=record), profile, raw=True)
        self.create_subscription(rm.msg_type(c.RECORDER_READY), c.RECORDER_READY.node_name,
                                 self._on_ready, qos.LATCHED_QOS)
        self.bag: LoopRecorder | None = None
        if out:
            try:
                self.bag = LoopRecorder(out, self.scn.cross_coupled)
            except OSError as exc:
                raise ParameterError(f"parameter output: cannot write {out}: "
                                     f"{exc.strerror or exc}") from None
        self._loop_thread = threading.Thread(target=self._run, name="manager-loop", daemon=True)
        self._halt = threading.Event()
        self._loop_started = threading.Event()
        self.create_timer(0.02, self._start_when_ready)

    def _make_loop(self, v: dict) -> ClosedLoop:
        """The loop over the simulator, or over the `udp` backend opened and enabled (as the
        driver's configure and activate); ParameterError if the backend fails them."""
        chunk = REALTIME_CHUNK_TICKS if self.realtime else None
        if self.backend_name == "sim":  # the scenario's simulator, in this process
            return ClosedLoop(self.scn, chunk_ticks=chunk)
        try:
            backend = make_backend(self.backend_name, **backend_kwargs(v))
            backend.open()
        except (BackendError, OSError, ValueError, RuntimeError) as exc:
            raise ParameterError(f"backend '{self.backend_name}' did not open: {exc}") from None
        try:
            return ClosedLoop(self.scn, backend=backend)
        except BackendError as exc:
            safe_state(backend)
            backend.close()
            raise ParameterError(f"backend '{self.backend_name}' did not activate: "
                                 f"{exc}") from None

    @property
    def backend(self) -> Backend:
        return self.loop.machine.backend

    def _on_ready(self, msg) -> None:
        if msg.data:
            self.ready = True

    def _on_estop(self, data: bytes, record: bool) -> None:
        """The e-stop (std_msgs/Bool, raw): applied by the loop thread before its next tick."""
        if record:
            self._estop_inputs.append(bytes(data))
        self._estop_wanted = bool(data[4])

    def _start_when_ready(self) -> None:
        if self.ready and not self._loop_started.is_set():
            self._loop_started.set()
            scenario = string_message(self.text)
            self._pub_scenario.publish(scenario)
            if self.bag is not None:
                self.bag.message(c.SCENARIO.name, self.scn.t0_ns, scenario)
            self._loop_thread.start()

    # -- one tick -----------------------------------------------------------------------
    def _messages(self, tick: Tick) -> list[tuple[str, bytes]]:
        """Tick's per-tick messages in the offline bag's order: (topic, CDR bytes)."""
        t, pack = tick.t_ns, self._packers
        pos, vel, acc, tan = tick.setpoint
        out = [(c.JOINT_STATES.name, pack[c.JOINT_STATES.name](t, *tick.measured)),
               (c.SETPOINT.name, pack[c.SETPOINT.name](t, *pos, *vel, *acc, *tan)),
               (c.CONTOUR_ERROR.name, pack[c.CONTOUR_ERROR.name](
                   t, *tick.tracking, *tick.contour, tick.magnitude))]
        if tick.cc is not None:
            out.append((c.CC_CORRECTION.name, pack[c.CC_CORRECTION.name](t, *tick.cc)))
        for a, (u, sat) in zip(c.AXES, tick.commands):
            name = c.COMMANDS[a].name
            out.append((name, pack[name](t, u, sat)))
        if tick.true is not None:
            out.append((c.DISTURBANCE.name, pack[c.DISTURBANCE.name](t, *tick.disturbance)))
            out.append((c.TRUE_POSITION.name, pack[c.TRUE_POSITION.name](t, *tick.true)))
        return out

    def _publish(self, tick: Tick) -> None:
        """Publish tick's messages (the commands first), record them, then its faults."""
        t = tick.t_ns
        msgs = self._messages(tick)
        pubs = self._tick_pubs
        first = 4 if tick.cc is not None else 3  # the three commands come next
        for name, data in msgs[first:first + 3]:
            pubs[name].publish(data)
        self._commands_out = time.monotonic()  # the latency's end (real time)
        for name, data in msgs[:first] + msgs[first + 3:]:
            pubs[name].publish(data)
        self._pub_clock.publish(_CLOCK.pack(b"\x00\x01\x00\x00", *c.split_stamp(t)))
        if self.bag is not None:
            self.bag.tick(t, msgs)
        self._faults(tick.faults)

    def _faults(self, faults: list[tuple[int, str, str, str]]) -> None:
        for ts, axis, code, detail in faults:
            data = fault_message(ts, axis, code, detail)
            self._pub_fault.publish(data)
            if self.bag is not None:
                self.bag.message(c.FAULT.name, ts, data)
                self.get_logger().warning(fault_line(code, axis, ts, detail))

    def _take_estop(self) -> None:
        """Record the e-stop inputs received since the last tick and apply the newest."""
        if self._estop_inputs:
            inputs, self._estop_inputs = self._estop_inputs, []
            if self.bag is not None:
                for data in inputs:  # unstamped: at t0, as the recorder node logs it
                    self.bag.message(c.ESTOP.name, self.scn.t0_ns, data)
        if self._estop_wanted != self._estop_applied:  # as the plant's e-stop input
            self._estop_applied = self._estop_wanted
            self._faults(self.loop.estop(self._estop_applied))

    def _wait_acked(self) -> None:
        if self.bag is not None and not self.expect_recorder:
            return
        t0 = time.monotonic()
        for pub in self._tick_pubs.values():
            while not self._halt.is_set() and not pub.wait_for_all_acked(
                    timeout=rclpy_duration(1.0)):
                pass
        self._ack_wait_s += time.monotonic() - t0

    # -- the loop thread ----------------------------------------------------------------
    def _run(self) -> None:
        try:
            self._loop()
        except OSError as exc:  # the bag: a full or read-only file system
            self._fail(exc)

    def _fail(self, exc: OSError) -> None:
        """A write error of the bag: one error line, the bag closed, the node stops."""
        assert self.bag is not None
        self.error = f"cannot write {self.bag.bag.path}: {exc.strerror or exc}"
        print(f"manager: error: {self.error}", file=sys.stderr, flush=True)
        try:
            self.bag.close()
        except OSError:
            pass
        self.finished = True

    def _schedule(self) -> str:
        """Real time: the loop thread SCHED_FIFO when permitted, the backend's threads too."""
        if not self.realtime:
            return "SCHED_OTHER"
        scheduler = fifo(self.rt_priority)
        if scheduler.startswith("SCHED_FIFO"):
            for t in self.backend.threads():
                fifo_thread(t, self.rt_priority)
        return scheduler

    def _loop(self) -> None:
        loop, n = self.loop, self.scn.n_ticks
        scheduler = self._schedule()
        cpu0 = time.process_time()
        wall0 = time.monotonic()
        misses = 0
        latencies = Histogram()
        worst_gap = 0.0
        written = 0.0  # monotonic time the last tick's commands were written (real time)
        period = 1.0 / self.scn.rate_hz
        slot0 = time.monotonic() + 0.01
        mono, sleep = time.monotonic, time.sleep
        while not loop.done and not self._halt.is_set():
            k = loop.k
            if self.realtime:
                slot = slot0 + k * period
                now = mono()
                if now < slot:
                    sleep(slot - now)
                    now = mono()
                if now - slot >= period:  # this tick starts after its slot: a miss
                    misses += 1
            if self._estop_inputs or self._estop_wanted != self._estop_applied:
                self._take_estop()
            try:
                tick = loop.step()
            except MachineLost as lost:  # the backend lost the hardware: no more ticks
                self._faults(lost.faults)
                break
            if self.realtime:
                now = mono()  # the commands are written: the machine holds them from here
                if written and now - written > worst_gap:
                    worst_gap = now - written
                written = now
            self._publish(tick)
            if self.realtime:
                latencies.add(self._commands_out - slot)
            elif loop.k % self.ack_every == 0:
                self._wait_acked()
            if loop.k % max(1, n // 10) == 0:
                print(f"progress {loop.k}/{n} ticks", file=sys.stderr, flush=True)
        loop_s = time.monotonic() - wall0  # to the last tick, before the final wait
        state = self._release()
        self._wait_acked()
        if self.bag is not None:
            self.bag.close()
        cpu = time.process_time() - cpu0

        def pct(q: float) -> float | None:
            return latencies.percentile(q) if latencies.count else None

        link = self.backend.link_figures()
        self.figures = {
            "ticks": loop.k, "deadline_misses": {a: misses for a in c.AXES},
            "latency_p50_s": pct(0.5), "latency_p99_s": pct(0.99),
            "worst_gap_s": worst_gap if self.realtime and loop.k > 1 else None,
            "cpu_s_per_tick": cpu / max(loop.k, 1),
            "wall_s": time.monotonic() - wall0, "loop_s": loop_s, "ack_wait_s": self._ack_wait_s,
            "scheduler": scheduler, "backend": self.backend_name,
            "faults": [f.code for f in loop.machine.safety.faults], "safe_state": state,
            **({"link": link} if link else {}),
        }
        self.figures = finite_or_none(self.figures)  # JSON: no NaN (no latencies)
        if self.stats_file:
            with open(self.stats_file, "w", encoding="utf-8") as fh:
                json.dump(self.figures, fh, allow_nan=False)
        self.get_logger().info(f"ran {loop.k} ticks: {json.dumps(self.figures, allow_nan=False)}")
        self.finished = True

    def _release(self) -> dict:
        """The machine in its safe state and the backend closed (once); the safe-state
        figures (amplifiers, brake, the volts last written)."""
        m = self.loop.machine
        if not self._released:
            self._released = True
            safe_state(m.backend)
            state = m.safe_state_figures()
            m.backend.close()
            return state
        return m.safe_state_figures()

    def on_shutdown(self) -> None:
        self._halt.set()
        if self._loop_thread.is_alive():
            self._loop_thread.join(timeout=5.0)
        if not self._loop_thread.is_alive():
            self._release()
        if self.bag is not None and not self.finished:  # stopped mid-run: a complete bag
            try:
                self.bag.close()
            except OSError as exc:
                self._fail(exc)


def rclpy_duration(seconds: float):
    from rclpy.duration import Duration

    return Duration(seconds=seconds)


def main() -> NoReturn:
    """The `manager` executable: spins until stopped or, recording itself, until the bag is
    closed; exit status 1 after a write error of the bag."""
    holder: list[ManagerNode] = []

    def factory() -> ManagerNode:
        holder.append(ManagerNode("manager"))
        return holder[0]

    def done() -> bool:
        return bool(holder) and holder[0].bag is not None and holder[0].finished

    status = run_nodes([factory], until=done, args=sys.argv)
    # the bag is closed: end without the interpreter's finalization (mill_ros.spin.exit_now)
    exit_now(status or (1 if holder and holder[0].error else 0))
