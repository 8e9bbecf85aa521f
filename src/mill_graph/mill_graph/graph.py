"""Launch-free runner of the node graph for a scenario.

`plan(scn, ...)` turns a scenario into the node list (package, executable, node name,
parameters, each checked against the node's schema) a user would start with `ros2 run`;
`run_graph` starts them as separate processes (`mode="graph"`, resolved through the ament
index exactly as ros2run does) or all in this process on one executor (`mode="composed"`),
waits for the recorder to hold every tick, then stops every node cleanly (SIGINT) and
leaves the bag.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from mill_bag.node_params import RECORDER
from mill_bag.output import KeepStaged
from mill_bag.recording import FAULT_LINE
from mill_common import contract as c
from mill_common.console import GraphError, Progress, RunFault
from mill_common.contract import AXES
from mill_common.paramschema import Schema
from mill_control.node_params import CONTOUR_ERROR, hinf_axis_schema, pid_axis_schema
from mill_control.specs import HinfSpec
from mill_graph import rtsched
from mill_graph.node_params import MANAGER
from mill_graph.rosenv import (
    DISCOVERY_RANGES,
    check_namespace,
    executable_path,
    fastdds_profile_env,
    ros_env,
)
from mill_live.node_params import LIVE
from mill_plant.node_params import AXIS_DRIVER, PLANT
from mill_sim.scenario import Scenario, section_text, stored_text
from mill_trajectory.node_params import TRAJECTORY

__all__ = ["NodeSpec", "NodeExit", "plan", "run_graph", "executable_path", "ros_env",
           "GraphError", "start_processes", "stop_processes", "run_composed", "run_processes",
           "write_params_file", "params_text", "DISCOVERY_RANGES", "plan_manager",
           "node_schema", "node_spec"]

PLANTS = ("plant_sim", "axis_driver")
BACKENDS = ("sim", "udp")


class RecorderDied(GraphError, RunFault, KeepStaged):
    """The recorder (or a manager recording itself) ended without closing its bag: a node
    died, so a fault (exit status 3, `NODE_EXIT <name>`), and what it wrote is kept in the
    staging directory for `millctl recover`."""

    def __init__(self, message: str, name: str = "recorder") -> None:
        GraphError.__init__(self, message)
        self.codes, self.where = (f"NODE_EXIT {name}",), ""


@dataclass(frozen=True)
class NodeSpec:
    package: str
    executable: str
    name: str
    params: dict[str, Any]


def node_schema(executable: str, axis: str = "x") -> Schema:
    """The parameter schema of an executable the runner starts (`axis`: of an axis node)."""
    schemas: dict[str, Callable[[str], Schema]] = {
        "recorder": lambda a: RECORDER, "manager": lambda a: MANAGER,
        "plant_sim": lambda a: PLANT, "axis_driver": lambda a: AXIS_DRIVER,
        "trajectory": lambda a: TRAJECTORY, "contour_error": lambda a: CONTOUR_ERROR,
        "hinf_axis": hinf_axis_schema, "pid_axis": pid_axis_schema, "live": lambda a: LIVE}
    return schemas[executable](axis)


def node_spec(package: str, executable: str, name: str, params: dict[str, Any]) -> NodeSpec:
    """A planned node, its parameters checked against the node's schema: a name the node
    does not declare, a wrong type or a value out of range raises ParameterError."""
    schema = node_schema(executable, params.get("axis", "x"))
    return NodeSpec(package, executable, name, schema.check(params))


def _recorder(scn: Scenario, bag_dir: Path, realtime: bool) -> NodeSpec:
    return node_spec("mill_bag", "recorder", "recorder", {
        "output": str(bag_dir), "cross_coupled": scn.cross_coupled, "simulated": True,
        "expected_ticks": scn.n_ticks, "t0_ns": scn.t0_ns, "drain_s": 1.0 if realtime else 0.0})


def _check_plant(plant: str, backend: str) -> None:
    if plant not in PLANTS:
        raise ValueError(f"plant must be one of {', '.join(PLANTS)}, got {plant!r}")
    if backend not in BACKENDS or (backend != "sim" and plant != "axis_driver"):
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)} (udp needs the "
                         f"axis_driver plant), got {backend!r} with {plant}")


def machine_params(scn: Scenario, realtime: bool = False,
                   stats_file: Path | None = None) -> dict[str, Any]:
    """The machine side's parameters of a scenario run (plant_sim's; axis_driver adds its
    backend's): also what the DAQ emulator of a `udp` run is started with."""
    return {
        "model": scn.machine.source, "rate_hz": scn.rate_hz, "t0_ns": scn.t0_ns,
        "n_ticks": scn.n_ticks, "seed": scn.seed,
        "disturbance": section_text(scn, "disturbance", []),
        "delay_ticks": scn.delay_ticks, "realtime": realtime, "cross_coupled": scn.cross_coupled,
        "expect_recorder": True, "scenario_text": stored_text(scn),
        "stats_file": str(stats_file or ""),
        **scn.safety.plant_params(),
    }


def plan(scn: Scenario, bag_dir: Path, realtime: bool = False, plant: str = "plant_sim",
         stats_file: Path | None = None, backend: str = "sim",
         daq_address: str = "127.0.0.1:47800") -> list[NodeSpec]:
    """The nodes of a scenario run and their parameters (`backend`, `daq_address`: the
    axis_driver's backend and, for `udp`, the DAQ's address), each checked against its
    node's schema. The nodes get the scenario itself, not a translation of it: the
    trajectory its stored text, the controllers its `controller:` section; each builds its
    part with the offline loop's own builders."""
    _check_plant(plant, backend)
    rate, t0, cc = scn.rate_hz, scn.t0_ns, scn.cross_coupled
    plant_params = machine_params(scn, realtime, stats_file)
    text = plant_params["scenario_text"]
    if plant == "axis_driver":
        plant_params.update(backend=backend, autostart=True)  # the runner activates it
        if backend == "udp":
            plant_params["address"] = daq_address
    law = {"rate_hz": rate, "cross_coupled": cc,
           "controller_yaml": section_text(scn, "controller", None),
           "model": scn.machine.source}
    axis_exe = "hinf_axis" if isinstance(scn.controller, HinfSpec) else "pid_axis"
    nodes = [_recorder(scn, bag_dir, realtime),
             node_spec("mill_plant", plant, plant, plant_params),
             node_spec("mill_trajectory", "trajectory", "trajectory",
                   {"rate_hz": rate, "t0_ns": t0, "scenario_text": text}),
             node_spec("mill_control", "contour_error", "contour_error", law),
             *(node_spec("mill_control", axis_exe, f"{axis_exe}_{a}", {"axis": a, **law})
               for a in AXES)]
    # the plant waits for the endpoints of this plan, and its nodes' readiness, before tick 0
    nodes[1] = node_spec("mill_plant", plant, plant,
                     {**plant_params, "graph_endpoints": _endpoints_yaml(nodes, cc),
                      "ready_nodes": _ready_nodes(nodes, cc)})
    return nodes


def plan_manager(scn: Scenario, bag_dir: Path, realtime: bool = False,
                 stats_file: Path | None = None, plant: str = "plant_sim",
                 backend: str = "sim", daq_address: str = "127.0.0.1:47800"
                 ) -> list[NodeSpec]:
    """The controller-manager run: one `manager` node that steps the whole loop, writes the
    bag in its own process and publishes every contract topic for viewers
    (`mill_graph.manager_node`); in real time its loop thread asks for SCHED_FIFO 50. Its
    machine side is the simulator in-process (`plant_sim`, or `axis_driver` on the `sim`
    backend), or the DAQ at `daq_address` (`axis_driver` on `udp`)."""
    _check_plant(plant, backend)
    params: dict[str, Any] = {
        "scenario_text": stored_text(scn), "realtime": realtime,
        "stats_file": str(stats_file or ""), "output": str(bag_dir), "expect_recorder": False,
        "rt_priority": rtsched.DEFAULT_PRIORITY if realtime else 0, "backend": backend}
    if backend == "udp":
        params["address"] = daq_address
    return [node_spec("mill_graph", "manager", "manager", params)]


# executable -> its role in mill_common.contract.node_topics (axis controllers: axis_topics)
_ROLES = {"plant_sim": "plant", "axis_driver": "plant", "trajectory": "trajectory",
          "contour_error": "contour", "recorder": "recorder"}


def _topics_of(n: NodeSpec, cross_coupled: bool) -> c.NodeTopics:
    """The contract topics of a planned node."""
    if "axis" in n.params:
        return c.axis_topics(n.params["axis"], cross_coupled)
    if n.executable in _ROLES:
        return c.node_topics(_ROLES[n.executable], cross_coupled)
    raise ValueError(f"no topic list for executable {n.executable!r}: add its role to "
                     "contract.node_topics and graph._ROLES")


def _endpoints_yaml(nodes: list[NodeSpec], cross_coupled: bool) -> str:
    """What the plant waits for before tick 0: {topic: [publishers, subscriptions]} of the
    planned nodes (YAML flow mapping)."""
    topics = [_topics_of(n, cross_coupled) for n in nodes]
    doc = {t: [p, s] for t, (p, s) in sorted(c.expected_endpoints(topics).items())}
    return yaml.safe_dump(doc, default_flow_style=True, width=10_000).strip()


def _ready_nodes(nodes: list[NodeSpec], cross_coupled: bool) -> str:
    """The planned nodes that report their readiness (publish mill/ready), by name."""
    return " ".join(n.name for n in nodes if c.READY in _topics_of(n, cross_coupled).publishes)


# -- processes ---------------------------------------------------------------------------
class _QuotingDumper(yaml.SafeDumper):
    """Quotes every string: rcl's parameter parser reads a bare `y` as a boolean."""


_QuotingDumper.add_representer(
    str, lambda d, s: d.represent_scalar("tag:yaml.org,2002:str", s, style="'"))


def params_text(nodes: list[NodeSpec], namespace: str = "") -> str:
    """The text of one --params-file for all nodes (a section per node, under
    `namespace`)."""
    doc = {f"{check_namespace(namespace)}/{n.name}" if namespace else n.name:
           {"ros__parameters": n.params} for n in nodes}
    return yaml.dump(doc, Dumper=_QuotingDumper, width=10_000)


def write_params_file(nodes: list[NodeSpec], path: Path, namespace: str = "") -> Path:
    """One --params-file for all nodes (`params_text`) at `path` (in a run's own staging
    directory)."""
    path.write_text(params_text(nodes, namespace))
    return path


# A node's stop statuses the runner accepts: 0, SIGINT's, and the end of a DDS teardown cut
# short after its nodes had closed (mill_ros.spin.TEARDOWN_SIGNAL; the node logs its stacks).
TEARDOWN_CUT = -signal.SIGALRM
STOPPED = (0, -signal.SIGINT, 130, TEARDOWN_CUT)


def stop_processes(procs: list[subprocess.Popen], timeout_s: float = 10.0,
                   stacks_s: float = 1.0) -> None:
    """SIGINT every process still running (and SIGCONT: a stopped one handles it); what has
    not stopped after timeout_s is asked for its stacks (SIGUSR1: a node writes them to its
    log), given stacks_s, then SIGKILLed."""
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
            with contextlib.suppress(ProcessLookupError):
                p.send_signal(signal.SIGCONT)  # a stopped node (SIGSTOP) handles it too
    end = time.monotonic() + timeout_s
    for p in procs:
        with contextlib.suppress(subprocess.TimeoutExpired):
            p.wait(max(0.1, end - time.monotonic()))
    late = [p for p in procs if p.poll() is None]
    for p in late:
        p.send_signal(signal.SIGUSR1)  # mill_ros.spin.STACK_SIGNAL
    end = time.monotonic() + stacks_s
    for p in late:
        try:
            p.wait(max(0.1, end - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def _tail(path: Path, n: int = 5) -> str:
    try:
        lines = path.read_text(errors="replace").strip().splitlines()
    except OSError:
        return ""
    return " | ".join(lines[-n:])


def _pdeathsig_setup(parent_pid: int) -> Callable[[], None]:
    """The child's set-up between fork and exec: SIGTERM when the runner dies (the node
    closes cleanly: the recorder its bag), and at once if the runner died already."""
    import ctypes

    libc = ctypes.CDLL(None, use_errno=True)

    def setup() -> None:
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
        if os.getppid() != parent_pid:
            os.kill(os.getpid(), signal.SIGTERM)

    return setup


_PR_SET_PDEATHSIG = 1


def start_processes(nodes: list[NodeSpec], workdir: Path, domain_id: int | None = None,
                    discovery: str | None = "LOCALHOST", namespace: str = ""
                    ) -> tuple[dict[str, subprocess.Popen], dict[str, Path]]:
    """Start each node as its own process (output to <workdir>/<node>.log), in `namespace`
    ("" = the root) if given, all in one new process group (a terminal's Ctrl-C reaches the
    runner, which stops them in order), each with a parent-death signal: nodes never outlive
    their runner, even after a SIGKILL."""
    params = write_params_file(nodes, workdir / "params.yaml", namespace)
    ns = ["-r", f"__ns:={namespace}"] if namespace else []
    # the runner's pid (mill_ros.spin.RUNNER_PID_ENV): a node whose runner died exits at once;
    # Fast DDS's heartbeats every 0.1 s (a sample a stopped node missed comes again quickly)
    env = {**ros_env(domain_id, discovery), **fastdds_profile_env(workdir),
           "MILL_RUNNER_PID": str(os.getpid())}
    procs: dict[str, subprocess.Popen] = {}
    logs: dict[str, Path] = {}
    setup = _pdeathsig_setup(os.getpid())
    group = 0  # the first node leads the run's process group
    try:
        for n in nodes:
            exe = executable_path(n.package, n.executable)
            logs[n.name] = workdir / f"{n.name}.log"
            with open(logs[n.name], "wb") as log:
                p = procs[n.name] = subprocess.Popen(
                    [str(exe), "--ros-args", "-r", f"__node:={n.name}", *ns,
                     "--params-file", str(params)],
                    env=env, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                    process_group=group, preexec_fn=setup)
            group = group or p.pid
    except BaseException:
        stop_processes(list(procs.values()))
        raise
    return procs, logs


def _signal_name(status: int | None) -> str:
    if status is not None and status < 0:
        with contextlib.suppress(ValueError):
            return f"status {status} ({signal.Signals(-status).name})"
    return f"status {status}"


@dataclass
class NodeExit:
    """A node that ended before the run did (not by the runner's stop), or (`stopped`) one
    found stopped (SIGSTOP: alive, never answering) when the plant's watchdog tripped or
    for longer than the runner waits for a fault."""

    name: str
    status: int | None
    detail: str  # the last lines of its log
    stopped: bool = False

    @property
    def code(self) -> str:
        """Its fault code in a run's summary: NODE_EXIT, or NODE_STOPPED."""
        return "NODE_STOPPED" if self.stopped else "NODE_EXIT"

    def describe(self) -> str:
        if self.stopped:
            return f"node {self.name} was stopped (SIGSTOP: process state T, not running)"
        return f"node {self.name} exited with {_signal_name(self.status)}" + (
            f": {self.detail}" if self.detail else "")


def _is_stopped(pid: int) -> bool:
    """The process is stopped (state T, by SIGSTOP, or t, by a tracer)."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            return fh.read().rsplit(b")", 1)[1].split()[0] in (b"T", b"t")
    except (OSError, IndexError):
        return False


# Recorded faults after which no tick comes unless a node answers again: the lockstep loop
# waits for a command that a watchdog found missing, or the machine's backend is gone. They
# end the run (the bag holds the fault and the safe state); other trips (following error,
# travel, NaN command, e-stop) hold the machine while the run completes.
STALLING_FAULTS = ("WATCHDOG ", "BACKEND ")


@dataclass
class _Watch:
    """What the runner reads from the recorder's log: progress lines, recorded faults."""

    label: str
    offset: int = 0
    faults: list[str] = field(default_factory=list)
    progress: Progress | None = None
    total: int = 0  # the ticks the progress lines count to

    def read(self, log: Path) -> None:
        try:
            with open(log, "rb") as fh:
                fh.seek(self.offset)
                chunk = fh.read()
        except OSError:
            return
        end = chunk.rfind(b"\n") + 1
        for line in chunk[:end].decode(errors="replace").splitlines():
            # rclpy's console format: "[INFO] [1765.12] [recorder]: progress 10/90 ticks"
            line = line.split("]: ", 1)[1] if line.startswith("[") and "]: " in line else line
            if line.startswith("progress "):
                self._progress(line[len("progress "):])
            elif line.startswith(FAULT_LINE):
                self.faults.append(line[len(FAULT_LINE):])
        self.offset += end

    def _progress(self, text: str) -> None:
        """A node's `progress K/N ticks` line, shown as every mode shows progress."""
        try:
            k, n = (int(x) for x in text.split()[0].split("/"))
        except ValueError:
            return
        if self.progress is None:
            self.progress = Progress(self.label)
        self.total = n
        self.progress(k, n)

    def done(self) -> None:
        """The run completed: its progress at 100 %."""
        if self.progress is not None:
            self.progress(self.total, self.total)


def _recorder_failed(status: int | None, log: Path, name: str = "recorder") -> GraphError:
    """A refusal or a write error of the recorder `name` (its one `NAME: error:` line), or
    its death (the bag so far kept for `millctl recover`)."""
    lines = [ln for ln in _tail(log, 50).split(" | ") if ": error: " in ln]
    if status in (1, 2) and lines:
        return GraphError(lines[-1].replace(": error: ", ": ", 1))
    return RecorderDied(f"node {name} exited with {_signal_name(status)}: {_tail(log, 3)}",
                        name)


def run_processes(nodes: list[NodeSpec], workdir: Path, timeout_s: float,
                  domain_id: int | None = None, label: str = "graph",
                  discovery: str | None = "LOCALHOST", namespace: str = "",
                  fault_wait_s: float = 10.0, after_fault_s: float = 1.0) -> list[NodeExit]:
    """Start the nodes as processes; wait for the recorder to finish; stop the rest.

    A node refusing its parameters (status 2) is a GraphError. Any other node that dies
    mid-run (a killed controller) ends the run once the plant's watchdog fault has been
    recorded (`after_fault_s` later, so the bag holds the safe state too), or `fault_wait_s`
    after the death if no fault comes; the recorder then closes the bag (SIGINT), which is
    kept, and the dead nodes are returned. A recorded WATCHDOG or BACKEND fault ends the run
    alike with every node alive (a node stopped by SIGSTOP, returned as `stopped`; a
    machine that lost its hardware). The recorder itself dying is a RecorderDied (a fault
    with the bag so far kept)."""
    procs, logs = start_processes(nodes, workdir, domain_id, discovery, namespace)
    # the process that records and ends the run: the recorder, or a manager recording itself
    finisher = "recorder" if "recorder" in procs else "manager"
    watch = _Watch(label)
    died: dict[str, NodeExit] = {}
    died_at = fault_at = 0.0
    stopped_since: dict[str, float] = {}  # node -> when it was first seen stopped
    try:
        recorder = procs[finisher]
        deadline = time.monotonic() + timeout_s
        while recorder.poll() is None:
            watch.read(logs[finisher])
            now = time.monotonic()
            for name, p in procs.items():
                if name == finisher or name in died or p.poll() is None:
                    continue
                if p.returncode == 2 and not died:  # a one-line parameter refusal
                    raise GraphError(f"node {name} exited with status 2: {_tail(logs[name])}")
                died[name] = NodeExit(name, p.returncode, _tail(logs[name], 2))
                print(f"{label}: {died[name].describe()}", file=sys.stderr, flush=True)
                died_at = died_at or now
            stalled = [f for f in watch.faults if f.startswith(STALLING_FAULTS)]
            if not died and stalled:
                # a node stopped answering, or the machine lost its hardware: the loop waits
                if not fault_at:
                    fault_at = now
                    what = " ".join(stalled[0].split()[:2]).removesuffix(" -")
                    print(f"{label}: the plant recorded {what}: ending the run",
                          file=sys.stderr, flush=True)
                if now - fault_at >= after_fault_s:
                    for name, p in procs.items():
                        if name != finisher and _is_stopped(p.pid):
                            died[name] = NodeExit(name, None, "", stopped=True)
                            print(f"{label}: {died[name].describe()}", file=sys.stderr,
                                  flush=True)
                    break
            # a node stopped so long that no watchdog of the loop can say it (the plant or
            # the recorder stopped): the run ends, the node named
            for name, p in procs.items():
                if not _is_stopped(p.pid):
                    stopped_since.pop(name, None)
                elif now - stopped_since.setdefault(name, now) > fault_wait_s:
                    died[name] = NodeExit(name, None, "", stopped=True)
                    print(f"{label}: node {name} stopped (SIGSTOP) for more than "
                          f"{fault_wait_s:.0f} s: ending the run", file=sys.stderr, flush=True)
            if any(e.stopped for e in died.values()):
                break
            if died:
                if watch.faults and not fault_at:
                    fault_at = now
                no_plant = any(n in PLANTS or n == "manager" for n in died)  # no machine left
                if (fault_at and now - fault_at >= after_fault_s) or no_plant or (
                        not fault_at and now - died_at > fault_wait_s):
                    break
            if now > deadline:
                for name in procs:  # where each node stands (the plant: what it waits for)
                    print(f"{label}: at the timeout, {name}: {_tail(logs[name], 1)}",
                          file=sys.stderr, flush=True)
                raise GraphError(f"run did not complete within {timeout_s:.0f} s "
                                 f"({finisher}: {_tail(logs[finisher], 2)})")
            time.sleep(0.05)
        if recorder.poll() is not None and recorder.returncode != 0:
            raise _recorder_failed(recorder.returncode, logs[finisher], finisher)
    finally:
        stop_processes(list(procs.values()))
    watch.read(logs[finisher])
    if recorder.returncode not in STOPPED:
        raise _recorder_failed(recorder.returncode, logs[finisher], finisher)
    for name, p in procs.items():
        if p.returncode == TEARDOWN_CUT:
            print(f"{label}: node {name} closed, then its DDS teardown was cut short (its "
                  f"stacks are in {logs[name]})", file=sys.stderr, flush=True)
    bad = {name: p.returncode for name, p in procs.items()
           if name not in died and p.returncode not in STOPPED}
    if bad and not died:
        name = next(iter(bad))
        raise GraphError(f"node {name} did not stop cleanly ({_signal_name(bad[name])}): "
                         f"{_tail(logs[name])}")
    if not died:
        watch.done()
    return list(died.values())


def node_class(package: str, executable: str) -> type:
    """The node class behind an executable, for composed runs."""
    from mill_bag.recorder_node import RecorderNode
    from mill_control.axis_node import HinfAxisNode, PidAxisNode
    from mill_control.contour_node import ContourErrorNode
    from mill_graph.manager_node import ManagerNode
    from mill_live.live_node import LiveNode
    from mill_plant.axis_driver_node import AxisDriverNode
    from mill_plant.plant_sim_node import PlantSimNode
    from mill_trajectory.trajectory_node import TrajectoryNode

    return {"recorder": RecorderNode, "manager": ManagerNode, "plant_sim": PlantSimNode,
            "axis_driver": AxisDriverNode, "trajectory": TrajectoryNode,
            "contour_error": ContourErrorNode, "hinf_axis": HinfAxisNode,
            "pid_axis": PidAxisNode, "live": LiveNode}[executable]


def run_composed(nodes: list[NodeSpec], timeout_s: float, domain_id: int | None = None,
                 extra: Sequence[Callable[[], Any]] = (),
                 discovery: str | None = "LOCALHOST", namespace: str = "",
                 label: str = "graph") -> None:
    """All nodes in this process, one executor (plus `extra` node factories: tests); the
    recorder's progress shown as every mode shows it (`label`: the run's name)."""
    from rclpy.parameter import Parameter

    from mill_ros.spin import run_nodes

    for k, v in ros_env(domain_id, discovery).items():
        if k.startswith("ROS_"):
            os.environ[k] = v
    made: list[Any] = []

    def factory(n: NodeSpec):
        def make():
            cls = node_class(n.package, n.executable)
            node = cls(n.name, namespace=check_namespace(namespace) or None,
                       parameter_overrides=[Parameter(k, value=v) for k, v in n.params.items()])
            if n.executable == "recorder":
                node.progress = Progress(label)
            made.append(node)
            return node
        return make

    deadline = time.monotonic() + timeout_s
    timed_out = {"flag": False}

    completed = {"flag": False}  # the recorder finished (not a SIGINT/SIGTERM)

    def until() -> bool:
        if time.monotonic() > deadline:
            timed_out["flag"] = True
            return True
        completed["flag"] = bool(made) and getattr(made[0], "finished", False)
        return completed["flag"]

    # Fast DDS prints some diagnostics to stdout (e.g. a stale shared-memory port); stdout
    # belongs to the CLI's results (--json), so the process's fd 1 points at stderr meanwhile.
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        status = run_nodes([factory(n) for n in nodes] + list(extra), until=until, args=[])
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)
    if status != 0:
        raise GraphError("a node refused its parameters (see above)")
    failed = [n.error for n in made if getattr(n, "error", "")]  # the recorder's write error
    if failed:
        raise GraphError(f"recorder: {failed[0]}")
    for n in made:  # a completed run's progress at 100 %
        if getattr(n, "progress", None) is not None and getattr(n, "finished", False):
            n.progress(n.expected, n.expected)
    if timed_out["flag"]:
        raise GraphError(f"run did not complete within {timeout_s:.0f} s")
    if not completed["flag"]:  # SIGINT/SIGTERM stopped the executor: an interrupted run
        raise KeyboardInterrupt


def run_graph(scn: Scenario, bag_dir: Path, mode: str, realtime: bool = False,
              plant: str = "plant_sim", domain_id: int | None = None,
              timeout_s: float | None = None, discovery: str = "LOCALHOST",
              backend: str = "sim", namespace: str = "",
              address: str | None = None, live_port: int | None = None) -> dict[str, Any]:
    """Run the scenario through the graph into `bag_dir`; return the plant's run figures
    (`discovery`: the nodes' ROS_AUTOMATIC_DISCOVERY_RANGE; `backend` `udp`: the driver,
    or the manager, reaches the DAQ at `address`, or without one a DAQ emulator process
    started for the run; `namespace`: of every node; `live_port`: the live node beside the
    run, serving it to Foxglove on 127.0.0.1 at that port)."""
    from mill_graph.daq import start_emulator, stop_emulator

    workdir = bag_dir.parent
    stats = workdir / "plant_stats.json"
    if mode not in ("graph", "composed", "manager"):
        raise ValueError(f"unknown mode {mode!r}")

    def nodes_for(daq_address: str = "127.0.0.1:47800") -> list[NodeSpec]:
        if mode == "manager":
            nodes = plan_manager(scn, bag_dir, realtime, stats, plant, backend, daq_address)
        else:
            nodes = plan(scn, bag_dir, realtime, plant, stats, backend, daq_address)
        if live_port is not None:  # beside the run: it only listens
            nodes.append(node_spec("mill_live", "live", "live", {"port": live_port}))
        return nodes

    nodes = nodes_for(address or "127.0.0.1:47800")  # checked before anything starts
    if timeout_s is None:
        # generous: a shared 2-core machine runs the lockstep graph at 100-1500 ticks/s
        timeout_s = 60.0 + scn.n_ticks / (scn.rate_hz if realtime else 20.0)
    emulator = None
    exits: list[NodeExit] = []
    if backend == "udp" and address is None:
        # the emulator stands in for the DAQ's hardware: in real time it runs SCHED_FIFO too
        emulator, address = start_emulator(
            machine_params(scn, realtime), workdir,
            priority=rtsched.DEFAULT_PRIORITY if realtime else 0)
        nodes = nodes_for(address)
    # real time: the nodes' processes (started by this thread, or composed in it) run
    # SCHED_FIFO when permitted; the manager asks for it for its loop thread only
    priority = rtsched.DEFAULT_PRIORITY if realtime and mode != "manager" else 0
    if live_port is not None:
        print(f"{scn.name}: live view on ws://127.0.0.1:{live_port or '<port in live.log>'} "
              "(Foxglove: open connection, Foxglove WebSocket; layout "
              "share/mill_live/layouts/mill_live.json)", file=sys.stderr, flush=True)
    try:
        with rtsched.priority_of_this_thread(priority) as scheduler:
            if mode in ("graph", "manager"):
                # a dead controller trips the plant's watchdog: wait that long, and some more
                watchdog_s = (scn.safety.watchdog_ticks / scn.rate_hz if realtime
                              else scn.safety.lockstep_timeout_s)
                exits = run_processes(nodes, workdir, timeout_s, domain_id, label=scn.name,
                                      discovery=discovery, namespace=namespace,
                                      fault_wait_s=watchdog_s + 5.0)
            else:
                run_composed(nodes, timeout_s, domain_id, discovery=discovery,
                             namespace=namespace, label=scn.name)
    except GraphError:
        if emulator is not None:  # the DAQ's side of a failed run (a dropped session?)
            stop_emulator(emulator)
            print(f"{scn.name}: daq_emulator: {_tail(workdir / 'daq_emulator.log', 3)}",
                  file=sys.stderr, flush=True)
        raise
    finally:
        if emulator is not None:
            stop_emulator(emulator)
    if not (bag_dir / "metadata.yaml").is_file():
        raise RecorderDied("the recorder left no complete bag")
    figures = json.loads(stats.read_text()) if stats.is_file() else {}
    if backend == "udp":
        figures["daq"] = ("DAQ emulator started for the run" if emulator is not None
                          else f"DAQ at {address}")
    if priority:
        figures["scheduler"] = scheduler
    if exits:
        figures["node_exits"] = [{"node": e.name, "status": e.status, "detail": e.detail,
                                  "code": e.code, "message": e.describe()} for e in exits]
    return figures
