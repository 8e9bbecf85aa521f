"""The ROS side of the machine, shared by `plant_sim` and `axis_driver`.

`PlantIO` owns the topics of the machine side (it publishes /clock, /joint_states, the
simulation-only ground truth and faults; it subscribes to the three commands, the setpoint
for the following-error check, and the e-stop), its timers and its wall-clock figures; what
a tick does is `mill_plant.machine_side.MachineSide`, the object the offline loop steps:

- lockstep: tick k+1 is sampled only when the commands of tick k for all three axes have
  arrived; the first sample waits until the graph is connected (the publishers and
  subscriptions of parameter `graph_endpoints`, which the graph runner computes from its
  plan, discovered and matched, and every other node's readiness report on mill/ready
  saying its own endpoints are matched as often: `mill_common.readiness`; the plan names
  those nodes, `ready_nodes`, or the plant counts the reports); a command
  missing for `lockstep_timeout_s`, counted from the publication of its tick's measurement
  (when the controllers' inputs were due), trips WATCHDOG;
- real time: a wall timer samples at the control rate; a command that missed its tick is
  counted and the last one held (one tick of delay); `watchdog_ticks` (>= 1) consecutive
  ticks without a command trip.

Every sample goes through the safety supervisor; a trip publishes /mill/fault and puts the
backend in its safe state (amplifiers disabled, brake engaged). Samples go on (so the run and
its bag complete), with 0 V applied.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import yaml
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.timer import Timer

from mill_common import contract as c
from mill_common.config import ConfigError, parse_yaml
from mill_common.console import finite_or_none
from mill_common.diagnostics import PeriodTally, Status, machine_status
from mill_common.machine import MachineModel, load_machine_model
from mill_common.readiness import parse_report, qualified_names, unready
from mill_common.timing import check_node_timing
from mill_common.wire import layouts
from mill_plant.backends import Backend
from mill_plant.cutting import Cutting, InputLoad, input_load
from mill_plant.disturbance import (
    CHUNK_TICKS,
    REALTIME_CHUNK_TICKS,
    DisturbanceTable,
    parse_disturbance_text,
)
from mill_plant.machine_side import MachineSide, machine_limits
from mill_plant.node_params import PLANT
from mill_plant.safety import Fault, safe_state
from mill_plant.sim import MachineSim
from mill_ros import messages as rm
from mill_ros import qos
from mill_ros.diagnostics_out import DiagnosticsOut
from mill_ros.inputs import InputSubscription
from mill_ros.params import ParameterError, declare
from mill_trajectory.planning import (
    program_spindle_rpm,
    setpoint_arrays,
    trajectory_of_scenario_text,
)

GRAPH_SETTLE_S = 0.2  # from the graph discovered to tick 0 (s)
UNREADY_FIRST_S = 2.0  # tick 0 held back this long: the plant says what it waits for (s)
UNREADY_LOG_S = 10.0  # and again this often while it waits (s)


@dataclass
class PlantConfig:
    """Parameters of the machine side (declared by `declare_plant_params`)."""

    model: MachineModel
    rate_hz: float
    t0_ns: int
    n_ticks: int  # 0 = run until stopped
    seed: int
    disturbance_text: str
    delay_ticks: int
    realtime: bool
    cross_coupled: bool
    expect_recorder: bool
    scenario_text: str
    watchdog_ticks: int
    following_error_m: float  # 0 = off
    lockstep_timeout_s: float
    stats_file: str  # where to write the run figures (JSON) at shutdown; "" = nowhere
    graph_endpoints: str = ""  # {topic: [pubs, subs]} to wait for; "" = the standard graph
    ready_nodes: str = ""  # the nodes whose readiness report tick 0 waits for; "" = counted

    def describe(self) -> str:
        """The configuration in one log line."""
        fe = (f"following error {self.following_error_m * 1e6:g} um"
              if self.following_error_m else "no following-error limit")
        timing = ("real time, watchdog " f"{self.watchdog_ticks} ticks" if self.realtime else
                  f"lockstep, timeout {self.lockstep_timeout_s:g} s")
        ticks = f"{self.n_ticks} ticks" if self.n_ticks else "until stopped"
        return (f"model {self.model.source}, {self.rate_hz:g} Hz, {ticks}, {timing}, {fe}, "
                f"disturbance {self.disturbance_text}")

    def make_sim(self) -> MachineSim:
        try:
            terms = parse_disturbance_text(self.disturbance_text)
        except ConfigError as exc:
            raise ParameterError(f"parameter disturbance: {exc}") from None
        # a plant run until stopped (n_ticks 0) has a disturbance without end; in real time
        # it is evaluated a few ticks at a time (no stall of the sampling at a chunk boundary)
        table = DisturbanceTable(terms, self.rate_hz, self.n_ticks or None, self.seed,
                                 REALTIME_CHUNK_TICKS if self.realtime else CHUNK_TICKS)
        return MachineSim(self.model, self.rate_hz, table, self.delay_ticks,
                          self._cutting_load(terms))

    def _cutting_load(self, terms: list) -> InputLoad | None:
        """The cutting load from the setpoints ahead: the trajectory of the scenario text
        (the same planner as the trajectory node; simulation only)."""
        if not any(isinstance(t, Cutting) for t in terms):
            return None
        if not self.scenario_text or not self.n_ticks:
            raise ParameterError("parameter disturbance: a cutting load needs "
                                    "scenario_text (its path) and n_ticks")
        try:
            traj, program = trajectory_of_scenario_text(self.scenario_text, self.rate_hz)
        except (ConfigError, ValueError) as exc:
            raise ParameterError(f"parameter scenario_text: {exc}") from None
        pos, vel = setpoint_arrays(traj, self.n_ticks)
        return input_load(terms, self.rate_hz, pos, vel, program_spindle_rpm(program))


def plant_config(v: dict[str, Any]) -> PlantConfig:
    """The machine side's configuration from its declared parameters (`node_params.PLANT`);
    ParameterError if `rate_hz` / `t0_ns` disagree with a given `scenario_text`."""
    if v["scenario_text"]:
        try:
            mismatch = check_node_timing(parse_yaml(v["scenario_text"], "scenario"),
                                         v["rate_hz"], v["t0_ns"])
        except ConfigError as exc:
            raise ParameterError(f"parameter scenario_text: {exc}") from None
        if mismatch:
            raise ParameterError(mismatch)
    return PlantConfig(
        model=load_machine_model(v["model"]), rate_hz=v["rate_hz"], t0_ns=v["t0_ns"],
        n_ticks=v["n_ticks"], seed=v["seed"], disturbance_text=v["disturbance"],
        delay_ticks=v["delay_ticks"], realtime=v["realtime"], cross_coupled=v["cross_coupled"],
        expect_recorder=v["expect_recorder"], scenario_text=v["scenario_text"],
        watchdog_ticks=v["watchdog_ticks"], following_error_m=v["following_error_m"],
        lockstep_timeout_s=v["lockstep_timeout_s"], stats_file=v["stats_file"],
        graph_endpoints=v["graph_endpoints"], ready_nodes=v["ready_nodes"])


def declare_plant_params(node: Node) -> PlantConfig:
    """Declare the machine side's parameters (`node_params.PLANT`) on `node`."""
    return plant_config(declare(node, PLANT))


@dataclass
class RunStats:
    """Real-time figures: command latency (s) per tick, ticks sampled."""

    ticks: int = 0
    latencies_s: list[float] = field(default_factory=list)


def parse_endpoints(text: str, cfg: PlantConfig) -> dict[str, tuple[int, int]]:
    """The `graph_endpoints` parameter ({topic: [publishers, subscriptions]} as YAML), or,
    when empty, the standard graph of the contract."""
    if not text:
        return c.expected_endpoints(c.standard_graph(cfg.cross_coupled, cfg.expect_recorder))
    try:
        doc = yaml.safe_load(text)
        out = {str(t): (int(n[0]), int(n[1])) for t, n in doc.items()}
    except (yaml.YAMLError, AttributeError, TypeError, ValueError, IndexError) as exc:
        raise ParameterError(f"parameter graph_endpoints: expected {{topic: [publishers, "
                             f"subscriptions]}}, got {text!r} ({exc})") from None
    return out


class PlantIO:
    """Topics, timers and wall-clock figures of the machine side; `machine` (a
    `MachineSide` around the backend) decides what each tick does."""

    def __init__(self, node: Node, cfg: PlantConfig, backend: Backend) -> None:
        self.node = node
        self.cfg = cfg
        self.machine = MachineSide(
            backend, machine_limits(cfg.model, cfg.following_error_m,
                                    cfg.watchdog_ticks if cfg.realtime else 0),
            cfg.rate_hz, cfg.t0_ns, cfg.n_ticks, cfg.lockstep_timeout_s)
        self.endpoints = parse_endpoints(cfg.graph_endpoints, cfg)
        self.running = False
        self.stats = RunStats()
        self._cmd: dict[str, tuple[int, float]] = {}  # axis -> (stamp ns, V), newest
        self._arrival: dict[str, float] = {}  # axis -> monotonic time of that command
        self._alive: set[str] = set()  # axes with a command received since the last tick
        self._recorder_ready = False
        self._clock_out, self._js_out = rm.ClockOut(), rm.JointStateOut()
        self._dist_out, self._true_out = rm.Vector3StampedOut(), rm.PointStampedOut()
        self._sent_at = 0.0
        self._final_state: dict | None = None  # the safe-state figures when sampling stopped
        q = qos.TICK_QOS
        self._pubs: list = []
        self._subs: list = []

        def mk(msgtype, topic, profile):
            self._pubs.append(node.create_publisher(msgtype, topic, profile))
            return self._pubs[-1]

        def sub(msgtype, topic, callback, profile, raw=False):
            self._subs.append(InputSubscription(node, msgtype, topic, callback, raw=raw)
                              if profile is qos.INPUT_QOS
                              else node.create_subscription(msgtype, topic, callback, profile,
                                                            raw=raw))
            return self._subs[-1]

        self.pub_clock = mk(rm.msg_type(c.CLOCK), c.CLOCK.node_name, 10)
        self.pub_js = mk(rm.msg_type(c.JOINT_STATES), c.JOINT_STATES.node_name, q)
        self.pub_dist = mk(rm.msg_type(c.DISTURBANCE), c.DISTURBANCE.node_name, q)
        self.pub_true = mk(rm.msg_type(c.TRUE_POSITION), c.TRUE_POSITION.node_name, q)
        self.pub_fault = mk(rm.msg_type(c.FAULT), c.FAULT.node_name, qos.LATCHED_QOS)
        self.pub_scn = mk(rm.msg_type(c.SCENARIO), c.SCENARIO.node_name, qos.LATCHED_QOS)
        # raw subscriptions decoded by the fixed CDR layouts (mill_common.wire)
        self._unpack_command = layouts()[c.COMMANDS["x"].name].unpacker()
        self._unpack_setpoint = layouts()[c.SETPOINT.name].unpacker("position")
        self._cmd_subs = {
            a: sub(rm.msg_type(c.COMMANDS[a]), c.COMMANDS[a].node_name,
                   partial(self.on_command, a), qos.INPUT_QOS, raw=True)
            for a in c.AXES}
        sub(rm.msg_type(c.SETPOINT), c.SETPOINT.node_name, self.on_setpoint, qos.INPUT_QOS,
            raw=True)
        # the e-stop from any publisher (volatile), and a latched one set before this started
        sub(rm.msg_type(c.ESTOP), c.ESTOP.node_name, self.on_estop, qos.EVENT_INPUT_QOS)
        sub(rm.msg_type(c.ESTOP), c.ESTOP.node_name, self.on_estop, qos.LATCHED_QOS)
        sub(rm.msg_type(c.READY), c.READY.node_name, self.on_ready, qos.READY_INPUT_QOS)
        self._ready: dict[str, dict] = {}  # node -> its newest readiness report
        self._ready_counts: dict[str, tuple[int, int]] | None = None  # resolved names
        self._ready_names: list[str] = []  # fully qualified `ready_nodes`
        self._unready_logged = 0.0  # monotonic time: first seen unready, then last logged
        sub(rm.msg_type(c.RECORDER_READY), c.RECORDER_READY.node_name, self.on_recorder_ready,
            qos.LATCHED_QOS)
        self._connected_at: float | None = None  # when the graph was first seen connected
        self._tally = PeriodTally()  # ticks sampled, for /diagnostics
        self._misses_seen: dict[str, int] = {}
        self._latencies_seen = 0
        self.diagnostics = DiagnosticsOut(node, self._diagnostics)
        self._graph_timer: Timer | None = None
        self._rt_timer: Timer | None = None
        self._watch_timer: Timer | None = None

    @property
    def backend(self) -> Backend:
        return self.machine.backend

    @property
    def safety(self):
        return self.machine.safety

    # -- start and stop ------------------------------------------------------------------
    def start(self) -> None:
        """Wait for the graph, then sample (called at start, or on lifecycle activate)."""
        if self.cfg.scenario_text:
            self.pub_scn.publish(rm.string(self.cfg.scenario_text))
        self.running = True
        self._final_state = None
        self._connected_at = None
        self._unready_logged = 0.0
        self._graph_timer = self.node.create_timer(0.01, self._check_graph)

    def stop(self) -> None:
        if self.running:  # before the node's close() / deactivate puts the backend safe anyway
            self._final_state = self.machine.safe_state_figures()
        self.running = False
        for t in (self._graph_timer, self._rt_timer, self._watch_timer):
            if t is not None:
                t.cancel()
                self.node.destroy_timer(t)
        self._graph_timer = self._rt_timer = self._watch_timer = None

    def shutdown(self, summary: bool = True) -> None:
        """The node is going away (SIGINT/SIGTERM, lifecycle shutdown or error): the machine
        safe first (amplifiers disabled, brake engaged; so the figures taken at stop show the
        state it leaves), sampling stopped, the backend closed, the run figures written."""
        safe_state(self.backend)
        self.stop()
        self.backend.close()
        if summary:
            self.write_summary()

    def close(self) -> None:
        """Stop, and release every publisher and subscription (lifecycle cleanup)."""
        self.stop()
        self.diagnostics.close()
        for s in self._subs:
            if isinstance(s, InputSubscription):
                s.destroy()
            else:
                self.node.destroy_subscription(s)
        for pub in self._pubs:
            self.node.destroy_publisher(pub)
        self._subs, self._pubs = [], []

    def _waiting_for(self) -> str:
        """What keeps tick 0 back ("" = nothing): the plan's endpoints not yet discovered,
        the plant's own not yet matched, the recorder, or the other nodes' readiness."""
        n = self.node
        req = self.endpoints
        for topic, (pubs, subs) in req.items():
            name = c.node_name_of(topic)
            found_pubs, found_subs = n.count_publishers(name), n.count_subscribers(name)
            if found_pubs < pubs or found_subs < subs:
                return (f"{topic}: {found_pubs} of {pubs} publishers, "
                        f"{found_subs} of {subs} subscriptions discovered")
        # Discovered is not yet matched: the plant's own endpoints must be matched too, or the
        # first samples go unanswered (in real time: a WATCHDOG trip at start).
        want, got = req.get(c.JOINT_STATES.name, (0, 0))[1], self.pub_js.get_subscription_count()
        if got < want:
            return f"{c.JOINT_STATES.name}: {got} of {want} subscriptions matched"
        for a, s in self._cmd_subs.items():
            want, got = req.get(c.COMMANDS[a].name, (0, 0))[0], s.get_publisher_count()
            if got < want:
                return f"{c.COMMANDS[a].name}: {got} of {want} publishers matched"
        if self.cfg.expect_recorder and not self._recorder_ready:
            return "the recorder's ready signal"
        missing = self.unready()  # every other node's endpoints matched as the plan expects
        return "the nodes' readiness: " + "; ".join(missing) if missing else ""

    def _check_graph(self) -> None:
        n = self.node
        waiting = self._waiting_for()
        if waiting:
            now = time.monotonic()
            if not self._unready_logged:
                self._unready_logged = now - UNREADY_LOG_S + UNREADY_FIRST_S
            elif now - self._unready_logged >= UNREADY_LOG_S:
                n.get_logger().info(f"waiting for {waiting}")
                self._unready_logged = now
            self._connected_at = None
            return
        # Discovered and matched, as every node reports: a short settle before tick 0.
        now = time.monotonic()
        if self._connected_at is None:
            self._connected_at = now
        if now - self._connected_at < GRAPH_SETTLE_S:
            return
        if self._graph_timer is not None:
            self._graph_timer.cancel()
            n.destroy_timer(self._graph_timer)
            self._graph_timer = None
        n.get_logger().info("graph connected; sampling "
                            + ("in real time" if self.cfg.realtime else "in lockstep"))
        if self.cfg.realtime:
            self._rt_timer = n.create_timer(1.0 / self.cfg.rate_hz, self._realtime_tick)
        else:
            self._watch_timer = n.create_timer(0.1, self._lockstep_watchdog)
            self._sample()

    # -- samples ---------------------------------------------------------------------------
    def _sample(self) -> None:
        """Read and publish the next tick."""
        m = self.machine
        s = m.sample(time.monotonic())
        if s is None:  # done, or the backend lost its hardware (a BACKEND fault)
            self._publish_faults(m.t_ns(m.k), m.new_faults())
            return
        t = s.t_ns
        self.pub_clock.publish(self._clock_out(t))
        if s.truth is not None:
            true, dist = s.truth
            self.pub_dist.publish(self._dist_out(t, dist))
            self.pub_true.publish(self._true_out(t, true))
        self._sent_at = time.monotonic()
        self.pub_js.publish(self._js_out(t, s.measured))
        m.inputs_due(self._sent_at)
        self.stats.ticks += 1
        self._tally.add(self._sent_at)

    def _publish_faults(self, t: int, faults: list[Fault]) -> None:
        for f in faults:
            self.pub_fault.publish(rm.fault(t, f.axis, f.code, f.detail))
            self.node.get_logger().error(f"FAULT {f.code} {f.axis}: {f.detail}")
        if faults:
            # Before the next sample: the trajectory must hold from the tick after the fault,
            # as the offline loop does, so its subscription gets the fault first (bounded).
            self.pub_fault.wait_for_all_acked(Duration(seconds=1.0))

    def _apply(self, commands: tuple[float, float, float]) -> None:
        m = self.machine
        t = m.t_ns(m.k)
        self._publish_faults(t, m.apply(commands))

    # -- inputs ------------------------------------------------------------------------------
    def on_command(self, axis: str, data: bytes) -> None:
        t, effort, _ = self._unpack_command(data)
        self._cmd[axis] = (t, effort)
        self._arrival[axis] = time.monotonic()
        self._alive.add(axis)
        m = self.machine
        if self.cfg.realtime or not self.running or m.done or not m.sampled:
            return
        tk = m.t_ns(m.k)
        cmd = self._cmd
        if all(cmd.get(a, (-1,))[0] == tk for a in c.AXES):
            self.stats.latencies_s.append(max(self._arrival.values()) - self._sent_at)
            self._apply((cmd["x"][1], cmd["y"][1], cmd["z"][1]))
            self._sample()

    def on_setpoint(self, data: bytes) -> None:
        m = self.machine
        t, x, y, z = self._unpack_setpoint(data)
        m.note_setpoint((t - m.t0_ns) // m.period_ns, (x, y, z))

    def on_ready(self, msg) -> None:
        report = parse_report(msg.data)
        if report is not None:
            self._ready[report["node"]] = report

    def unready(self) -> list[str]:
        """What the other nodes' readiness reports still lack ([] = ready; mill_common.
        readiness): a report of each node of `ready_nodes` (without names: as many reports
        as the plan has publishers of mill/ready), each endpoint matched as often as the
        plan's counts of its topic."""
        if self._ready_counts is None:
            n = self.node
            self._ready_counts = {n.resolve_topic_name(c.node_name_of(t)): counts
                                  for t, counts in self.endpoints.items()}
            self._ready_names = qualified_names(self.cfg.ready_nodes, n.get_namespace())
        return unready(self._ready, self._ready_counts,
                       self._ready_names or self.endpoints.get(c.READY.name, (0, 0))[0])

    def on_recorder_ready(self, msg) -> None:
        self._recorder_ready = self._recorder_ready or bool(msg.data)

    def on_estop(self, msg) -> None:
        self._publish_faults(*self.machine.estop(bool(msg.data)))

    # -- timers ----------------------------------------------------------------------------
    def _lockstep_watchdog(self) -> None:
        if not self.running:
            return
        m = self.machine
        tk = m.t_ns(m.k)
        got = [a for a in c.AXES if self._cmd.get(a, (-1,))[0] == tk]
        self._publish_faults(tk, m.overdue(time.monotonic(), got))

    def _realtime_tick(self) -> None:
        m = self.machine
        if m.done:
            return
        if m.sampled:
            tk = m.t_ns(m.k)
            u, on_time, faults = m.realtime_commands(self._cmd, self._alive)
            for a in on_time:
                self.stats.latencies_s.append(self._arrival[a] - self._sent_at)
            self._publish_faults(tk, faults)
            self._alive = set()
            self._apply(u)
        self._sample()

    def _diagnostics(self) -> list[Status]:
        """This second's status of the machine side (for /diagnostics)."""
        m = self.machine
        period_ticks, _ = self._tally.close_period()
        misses = dict(m.misses.per_axis)
        period = {a: n - self._misses_seen.get(a, 0) for a, n in misses.items()}
        self._misses_seen = misses
        lat = self.stats.latencies_s[self._latencies_seen:]
        self._latencies_seen = len(self.stats.latencies_s)
        waiting = self._tally.waiting_s(time.monotonic()) if self.running and not m.done \
            else 0.0
        return [machine_status(self.node.get_name(), ticks=self.stats.ticks,
                               period_ticks=period_ticks,
                               faults=[f.code for f in self.safety.faults], misses=misses,
                               period_misses=period, latencies_s=lat, waiting_s=waiting,
                               realtime=self.cfg.realtime,
                               amplifiers_enabled=self.backend.amplifiers_enabled)]

    def summary(self) -> dict:
        lat = sorted(self.stats.latencies_s)

        def pct(q: float) -> float:
            return lat[min(len(lat) - 1, int(q * len(lat)))] if lat else math.nan

        return {"ticks": self.stats.ticks,
                "deadline_misses": dict(self.machine.misses.per_axis),
                "latency_p50_s": pct(0.5), "latency_p99_s": pct(0.99),
                "faults": [f.code for f in self.safety.faults],
                "safe_state": self._final_state or self.machine.safe_state_figures(),
                **({"link": link} if (link := self.backend.link_figures()) else {})}

    def write_summary(self) -> None:
        """Log the run figures and write them to `stats_file` when one is configured."""
        summary = finite_or_none(self.summary())  # JSON: no NaN (a run without latencies)
        self.node.get_logger().info("run figures: " + json.dumps(summary, allow_nan=False))
        if self.cfg.stats_file:
            try:
                with open(self.cfg.stats_file, "w", encoding="utf-8") as fh:
                    json.dump(summary, fh)
            except OSError as exc:  # a full disk: the figures are in the log line above
                self.node.get_logger().error(f"cannot write {self.cfg.stats_file}: "
                                             f"{exc.strerror or exc}")
