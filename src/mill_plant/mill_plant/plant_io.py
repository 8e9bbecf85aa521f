"""The sampling side of the graph, shared by `plant_sim` and `axis_driver`.

`PlantIO` owns the topics of the machine side (it publishes /clock, /joint_states, the
simulation-only ground truth and faults; it subscribes to the three commands, the setpoint
for the following-error check, and the e-stop) and decides when the next sample exists:

- lockstep: tick k+1 is sampled only when the commands of tick k for all three axes have
  arrived; the first sample waits until the graph is connected (every expected publisher
  and subscriber discovered); a command missing for `lockstep_timeout_s` trips WATCHDOG;
- real time: a wall timer samples at the control rate; a command that missed its tick is
  counted and the last one held (one tick of delay); `watchdog_ticks` consecutive misses trip.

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

from rclpy.node import Node
from rclpy.timer import Timer

from mill_common import contract as c
from mill_common import rosnode as rn
from mill_common.config import ConfigError, parse_yaml
from mill_plant.backends import Backend
from mill_plant.cutting import Cutting, InputLoad, input_load
from mill_plant.disturbance import DisturbanceTable, parse_disturbances
from mill_plant.model import MachineModel, load_machine_model
from mill_plant.safety import Fault, SafetyLimits, SafetySupervisor, safe_state
from mill_plant.sim import MachineSim
from mill_trajectory.planning import (
    program_spindle_rpm,
    setpoint_arrays,
    trajectory_of_scenario_text,
)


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

    def make_sim(self) -> MachineSim:
        try:
            sec = parse_yaml(f"terms: {self.disturbance_text}", "disturbance")
            terms = parse_disturbances(sec.sections("terms", []))
        except ConfigError as exc:
            raise rn.ParameterError(f"parameter disturbance: {exc}") from None
        table = DisturbanceTable(terms, self.rate_hz, self.n_ticks or 1, self.seed)
        return MachineSim(self.model, self.rate_hz, table, self.delay_ticks,
                          self._cutting_load(terms))

    def _cutting_load(self, terms: list) -> InputLoad | None:
        """The cutting load from the setpoints ahead: the trajectory of the scenario text
        (the same planner as the trajectory node; simulation only)."""
        if not any(isinstance(t, Cutting) for t in terms):
            return None
        if not self.scenario_text or not self.n_ticks:
            raise rn.ParameterError("parameter disturbance: a cutting load needs "
                                    "scenario_text (its path) and n_ticks")
        try:
            traj, program = trajectory_of_scenario_text(self.scenario_text, self.rate_hz)
        except (ConfigError, ValueError) as exc:
            raise rn.ParameterError(f"parameter scenario_text: {exc}") from None
        pos, vel = setpoint_arrays(traj, self.n_ticks)
        return input_load(terms, self.rate_hz, pos, vel, program_spindle_rpm(program))


def declare_plant_params(node: Node) -> PlantConfig:
    p = rn.Params(node)
    model = load_machine_model(p.string("model", "machine_default", "machine model file"))
    fe_um = p.number("following_error_um", 0.0, "per-axis following-error limit (um); 0 = off",
                     lo=0.0)
    return PlantConfig(
        model=model,
        rate_hz=p.number("rate_hz", 1000.0, "control (sampling) rate (Hz)", positive=True),
        t0_ns=p.integer("t0_ns", c.DEFAULT_T0_NS, "stamp of tick 0 (ns)", lo=1),
        n_ticks=p.integer("n_ticks", 0, "ticks to sample, then stop (0 = until stopped)"),
        seed=p.integer("seed", 0, "seed of the noise disturbances"),
        disturbance_text=p.string("disturbance", "[]",
                                  "disturbance terms as YAML (scenario `disturbance:` syntax)"),
        delay_ticks=p.integer("delay_ticks", 0, "extra command delay (0 or 1 tick)", hi=1),
        realtime=p.boolean("realtime", False, "sample on a wall timer instead of lockstep"),
        cross_coupled=p.boolean("cross_coupled", False,
                                "the graph has a cross-coupling controller (graph check)"),
        expect_recorder=p.boolean("expect_recorder", False,
                                  "wait for the recorder before the first sample"),
        scenario_text=p.string("scenario_text", "", "scenario YAML to publish on /mill/scenario"),
        watchdog_ticks=p.integer("watchdog_ticks", 20,
                                 "real time: consecutive missed command ticks that trip"),
        following_error_m=fe_um * 1e-6,
        lockstep_timeout_s=p.number("lockstep_timeout_s", 5.0,
                                    "lockstep: a command missing this long trips (s)",
                                    positive=True),
        stats_file=p.string("stats_file", "", "write run figures (JSON) here at shutdown"),
    )


@dataclass
class RunStats:
    """Real-time figures: deadline misses and command latency (s), per tick."""

    ticks: int = 0
    misses: dict[str, int] = field(default_factory=lambda: {a: 0 for a in c.AXES})
    latencies_s: list[float] = field(default_factory=list)


class PlantIO:
    """Topics and tick logic of the machine side; `backend` does the I/O."""

    def __init__(self, node: Node, cfg: PlantConfig, backend: Backend) -> None:
        self.node = node
        self.cfg = cfg
        self.backend = backend
        self.period_ns = c.period_ns(cfg.rate_hz)
        fe = cfg.following_error_m or None
        self.safety = SafetySupervisor(SafetyLimits.from_model(
            cfg.model, (fe, fe, fe) if fe else None, cfg.watchdog_ticks if cfg.realtime else 0))
        self.k = 0  # next tick to sample
        self.done = False
        self.running = False
        self.stats = RunStats()
        self._cmd: dict[str, tuple[int, float, float]] = {}  # axis -> (stamp, u, arrival)
        self._alive: set[str] = set()  # axes with a command received since the last tick
        self._recorder_ready = False
        self._clock_out, self._js_out = rn.ClockOut(), rn.JointStateOut()
        self._dist_out, self._true_out = rn.Vector3StampedOut(), rn.PointStampedOut()
        self._held = (0.0, 0.0, 0.0)
        self._setpoints: dict[int, tuple[float, float, float]] = {}
        self._measured: tuple[float, float, float] | None = None
        self._sent_at = 0.0
        self._last_progress = time.monotonic()
        self._published = 0  # faults of self.safety.faults already published
        self._outputs = (0.0, 0.0, 0.0)  # V last written to the backend
        self._final_state: dict | None = None  # the safe-state figures when sampling stopped
        q = rn.TICK_QOS
        mk = node.create_publisher
        self.pub_clock = mk(rn.msg_type(c.CLOCK), c.CLOCK.name, 10)
        self.pub_js = mk(rn.msg_type(c.JOINT_STATES), c.JOINT_STATES.name, q)
        self.pub_dist = mk(rn.msg_type(c.DISTURBANCE), c.DISTURBANCE.name, q)
        self.pub_true = mk(rn.msg_type(c.TRUE_POSITION), c.TRUE_POSITION.name, q)
        self.pub_fault = mk(rn.msg_type(c.FAULT), c.FAULT.name, rn.LATCHED_QOS)
        self.pub_scn = mk(rn.msg_type(c.SCENARIO), c.SCENARIO.name, rn.LATCHED_QOS)
        self._cmd_subs = {
            a: node.create_subscription(rn.msg_type(c.COMMANDS[a]), c.COMMANDS[a].name,
                                        partial(self.on_command, a), q)
            for a in c.AXES}
        node.create_subscription(rn.msg_type(c.SETPOINT), c.SETPOINT.name, self.on_setpoint, q)
        node.create_subscription(rn.msg_type(c.ESTOP), c.ESTOP.name, self.on_estop,
                                 rn.LATCHED_QOS)
        node.create_subscription(rn.msg_type(c.RECORDER_READY), c.RECORDER_READY.name,
                                 self.on_recorder_ready, rn.LATCHED_QOS)
        self._graph_timer: Timer | None = None
        self._rt_timer: Timer | None = None
        self._watch_timer: Timer | None = None

    # -- start and stop ------------------------------------------------------------------
    def start(self) -> None:
        """Wait for the graph, then sample (called at start, or on lifecycle activate)."""
        if self.cfg.scenario_text:
            self.pub_scn.publish(rn.string(self.cfg.scenario_text))
        self.running = True
        self._final_state = None
        self._graph_timer = self.node.create_timer(0.01, self._check_graph)

    def stop(self) -> None:
        if self.running:  # before the node's close() / deactivate puts the backend safe anyway
            self._final_state = self.safe_state_figures()
        self.running = False
        for t in (self._graph_timer, self._rt_timer, self._watch_timer):
            if t is not None:
                t.cancel()
                self.node.destroy_timer(t)
        self._graph_timer = self._rt_timer = self._watch_timer = None

    def _requirements(self) -> dict[str, tuple[int, int]]:
        """topic -> (publishers, subscribers) that must be discovered before tick 0."""
        rec = 1 if self.cfg.expect_recorder else 0
        cc = self.cfg.cross_coupled
        req = {
            c.JOINT_STATES.name: (1, 5 + rec),
            c.SETPOINT.name: (1, 4 + rec + 1),  # 3 axes, contour node, this node
            c.CONTOUR_ERROR.name: (1, rec),
        }
        for a in c.AXES:
            req[c.COMMANDS[a].name] = (1, 1 + rec)
        if cc:
            req[c.CC_CORRECTION.name] = (1, 3 + rec)
        if rec:
            for t in (c.DISTURBANCE, c.TRUE_POSITION, c.FAULT, c.SCENARIO):
                req[t.name] = (1, 1)
        return req

    def _check_graph(self) -> None:
        n = self.node
        req = self._requirements()
        for topic, (pubs, subs) in req.items():
            if n.count_publishers(topic) < pubs or n.count_subscribers(topic) < subs:
                return
        # Discovered is not yet matched: the plant's own endpoints must be matched too, or the
        # first samples go unanswered (in real time: a WATCHDOG trip at start).
        if self.pub_js.get_subscription_count() < req[c.JOINT_STATES.name][1] or any(
                s.get_publisher_count() < 1 for s in self._cmd_subs.values()):
            return
        if self.cfg.expect_recorder and not self._recorder_ready:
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
            self._last_progress = time.monotonic()  # the watchdog counts from tick 0
            self._watch_timer = n.create_timer(0.1, self._lockstep_watchdog)
            self._sample()

    # -- samples ---------------------------------------------------------------------------
    def _t(self, k: int) -> int:
        return self.cfg.t0_ns + k * self.period_ns

    def _sample(self) -> None:
        """Read and publish tick self.k."""
        k = self.k
        if self.cfg.n_ticks and k >= self.cfg.n_ticks:
            self.done = True
            return
        t = self._t(k)
        y = self.backend.read_encoders(k)
        self._measured = y
        self.pub_clock.publish(self._clock_out(t))
        truth = self.backend.ground_truth(k)
        if truth is not None:
            true, dist = truth
            self.pub_dist.publish(self._dist_out(t, dist))
            self.pub_true.publish(self._true_out(t, true))
        self._sent_at = time.monotonic()
        self.pub_js.publish(self._js_out(t, y))
        self.stats.ticks += 1

    def _apply(self, k: int, commands: tuple[float, float, float]) -> None:
        """Safety checks of tick k, then the commands to the backend; k advances."""
        t = self._t(k)
        assert self._measured is not None  # _sample() of tick k came before
        fault = self.safety.check_measurement(k, self._measured, self._setpoints.pop(t, None))
        self._report(t, fault)
        out = []
        for a, u in zip(c.AXES, commands):
            v, fault = self.safety.check_command(a, u)
            self._report(t, fault)
            out.append(v)
        self._outputs = (out[0], out[1], out[2])
        self.backend.write_commands(k, self._outputs)
        for old in [s for s in self._setpoints if s <= t]:
            del self._setpoints[old]
        self.k = k + 1

    def _report(self, t: int, fault: Fault | None) -> None:
        """Safe state and /mill/fault for every fault latched since the last report (a check
        returns only its first new fault; several axes can trip in one tick)."""
        new = self.safety.faults[self._published:]
        if fault is None and not new:
            return
        self._published = len(self.safety.faults)
        safe_state(self.backend)
        for f in new:
            self.pub_fault.publish(rn.fault(t, f.axis, f.code, f.detail))
            self.node.get_logger().error(f"FAULT {f.code} {f.axis}: {f.detail}")

    # -- inputs ------------------------------------------------------------------------------
    def on_command(self, axis: str, msg) -> None:
        t = rn.stamp_of(msg)
        self._cmd[axis] = (t, msg.effort, time.monotonic())
        self._alive.add(axis)
        if self.cfg.realtime or not self.running or self.done:
            return
        tk = self._t(self.k)
        if all(self._cmd.get(a, (-1,))[0] == tk for a in c.AXES):
            u = tuple(self._cmd[a][1] for a in c.AXES)
            self.stats.latencies_s.append(max(self._cmd[a][2] for a in c.AXES) - self._sent_at)
            self._last_progress = time.monotonic()
            self._apply(self.k, u)  # type: ignore[arg-type]
            self._sample()

    def on_setpoint(self, msg) -> None:
        self._setpoints[rn.stamp_of(msg)] = rn.xyz(msg.position)

    def on_recorder_ready(self, msg) -> None:
        self._recorder_ready = self._recorder_ready or bool(msg.data)

    def on_estop(self, msg) -> None:
        fault = self.safety.estop(bool(msg.data))
        self._report(self._t(max(self.k - 1, 0)), fault)

    # -- timers ----------------------------------------------------------------------------
    def _lockstep_watchdog(self) -> None:
        if self.done or not self.running:
            return
        waited = time.monotonic() - self._last_progress
        if waited > self.cfg.lockstep_timeout_s and self.safety.tripped is None:
            tk = self._t(self.k)
            missing = [a for a in c.AXES if self._cmd.get(a, (-1,))[0] != tk]
            for a in missing:
                self._report(tk, self.safety.trip(Fault(
                    a, "WATCHDOG", f"{a}: no command for tick {self.k} within "
                    f"{self.cfg.lockstep_timeout_s:g} s (lockstep)")))

    def _realtime_tick(self) -> None:
        if self.done:
            return
        if self.k > 0 or self._measured is not None:
            k = self.k
            tk = self._t(k)
            u = []
            for i, a in enumerate(c.AXES):
                got = self._cmd.get(a)
                if got is not None and got[0] == tk:
                    u.append(got[1])
                    self.stats.latencies_s.append(got[2] - self._sent_at)
                else:
                    # missed its tick: hold the newest command received (as a DAC would)
                    u.append(got[1] if got is not None else self._held[i])
                    self.stats.misses[a] += 1
            # the watchdog watches for commands that stop, not for late ones
            self._report(tk, self.safety.end_tick(k, self._alive))
            self._alive = set()
            self._held = (u[0], u[1], u[2])
            self._apply(k, self._held)
        self._sample()

    def summary(self) -> dict:
        lat = sorted(self.stats.latencies_s)

        def pct(q: float) -> float:
            return lat[min(len(lat) - 1, int(q * len(lat)))] if lat else math.nan

        return {"ticks": self.stats.ticks, "deadline_misses": dict(self.stats.misses),
                "latency_p50_s": pct(0.5), "latency_p99_s": pct(0.99),
                "faults": [f.code for f in self.safety.faults],
                "safe_state": self._final_state or self.safe_state_figures()}

    def safe_state_figures(self) -> dict:
        """The backend's enable and brake state and the volts last written to it."""
        return {"amplifiers_enabled": bool(self.backend.amplifiers_enabled),
                "brake_engaged": bool(self.backend.brake_engaged),
                "outputs_v": list(self._outputs)}

    def write_summary(self) -> None:
        """Log the run figures and write them to `stats_file` when one is configured."""
        summary = self.summary()
        self.node.get_logger().info("run figures: " + json.dumps(summary))
        if self.cfg.stats_file:
            try:
                with open(self.cfg.stats_file, "w", encoding="utf-8") as fh:
                    json.dump(summary, fh)
            except OSError as exc:  # a full disk: the figures are in the log line above
                self.node.get_logger().error(f"cannot write {self.cfg.stats_file}: "
                                             f"{exc.strerror or exc}")
