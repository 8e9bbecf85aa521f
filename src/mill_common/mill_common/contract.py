"""The interface contract: topics, message types, units, time stamps, tick order.

This module is the single definition used by the offline bag writer, the nodes, the
recorder and the analysis. Units on every topic are SI (REP 103): metres, seconds, volts.

Time: tick k = 0..N-1 carries the stamp t_k = t0 + k * round(1e9 / rate) in integer
nanoseconds (t0 = 1 s by default, since a zero stamp reads as "no time yet" under
use_sim_time). A bag's log time for a message is its header stamp. The maths is indexed by k
and never reads a stamp back.

One tick: measurement y_k and setpoint r_k -> contour error (and, cross-coupled, the
correction c_k) -> each axis command u_k from r_k - y_k (+ c_k component) -> u_k held over
[t_k, t_{k+1}) gives y_{k+1}.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from pathlib import Path

AXES: tuple[str, str, str] = ("x", "y", "z")
FRAME_ID = "machine"
DEFAULT_T0_NS = 1_000_000_000


@dataclass(frozen=True)
class Topic:
    name: str  # the contract's name: what the root namespace resolves to, and the bag's name
    msgtype: str  # ROS 2 type name, e.g. 'mill_msgs/msg/Setpoint'
    per_tick: bool = True  # one message per control tick
    global_name: bool = False  # the nodes use `name` as is (else relative: see node_name)

    @property
    def node_name(self) -> str:
        """The name a node uses: relative (`mill/setpoint`), so `-r __ns:=/m1` moves the topic
        to /m1/mill/setpoint; in the root namespace it resolves to `name`. /clock stays
        global (ROS time sources subscribe to /clock)."""
        return self.name if self.global_name else self.name.lstrip("/")


SETPOINT = Topic("/mill/setpoint", "mill_msgs/msg/Setpoint")
JOINT_STATES = Topic("/joint_states", "sensor_msgs/msg/JointState")
COMMANDS = {a: Topic(f"/mill/{a}/command", "mill_msgs/msg/AxisCommand") for a in AXES}
CONTOUR_ERROR = Topic("/mill/contour_error", "mill_msgs/msg/ContourError")
CC_CORRECTION = Topic("/mill/cc_correction", "geometry_msgs/msg/Vector3Stamped")
DISTURBANCE = Topic("/mill/disturbance", "geometry_msgs/msg/Vector3Stamped")
TRUE_POSITION = Topic("/mill/true_position", "geometry_msgs/msg/PointStamped")
FAULT = Topic("/mill/fault", "mill_msgs/msg/Fault", per_tick=False)
ESTOP = Topic("/mill/estop", "std_msgs/msg/Bool", per_tick=False)
CLOCK = Topic("/clock", "rosgraph_msgs/msg/Clock", global_name=True)
# The recorder says (latched) when every one of its subscriptions is matched: the plant
# waits for it before the first sample, so a bag never misses the start of a topic.
RECORDER_READY = Topic("/mill/recorder/ready", "std_msgs/msg/Bool", per_tick=False)
# Every other node of the graph says (latched, JSON text: `ready_report`) how many endpoints
# each of its contract publishers and input subscriptions has matched, again on each change:
# the plant samples tick 0 only when every planned node reports what the plan expects, so a
# late DDS match between two other nodes cannot cost ticks.
READY = Topic("/mill/ready", "std_msgs/msg/String", per_tick=False)
# The scenario itself, stored once in every bag (YAML text).
SCENARIO = Topic("/mill/scenario", "std_msgs/msg/String", per_tick=False)
SCENARIO_NAME_PREFIX = "# mill scenario: "  # the stored text's first line: its name


def scenario_name_of_text(text: str, default: str) -> str:
    """The name a stored scenario text carries on its first line (`# mill scenario: NAME`),
    else `default`."""
    first = text.split("\n", 1)[0]
    return (first[len(SCENARIO_NAME_PREFIX):].strip() if first.startswith(SCENARIO_NAME_PREFIX)
            else default)

# Each node's status once per second of its clock (diagnostic_msgs; graph runs only).
DIAGNOSTICS = Topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", per_tick=False)


@dataclass(frozen=True)
class OfferedQos:
    """The QoS a publisher offers, as DDS discovery reports it (and rosbag2 records it:
    history and depth are not announced, so they read `unknown`, 0)."""

    reliability: str = "reliable"  # or "best_effort"
    durability: str = "transient_local"  # or "volatile"


# Every contract topic has one publisher in the graph, offering RELIABLE + TRANSIENT_LOCAL
# (depth 1000 per tick, 10 latched: see the nodes' QoS), except /clock and /diagnostics
# (depth 10, volatile) and the e-stop, which the graph only listens to.
_OFFERED_EXCEPTIONS: dict[str, tuple[OfferedQos, ...]] = {
    CLOCK.name: (OfferedQos(durability="volatile"),),
    DIAGNOSTICS.name: (OfferedQos(durability="volatile"),),
    ESTOP.name: (),
}


def offered_qos(topic: Topic) -> tuple[OfferedQos, ...]:
    """What the graph's publishers of `topic` offer (offline bags store this)."""
    return _OFFERED_EXCEPTIONS.get(topic.name, (OfferedQos(),))


def tick_topics(cross_coupled: bool, simulated: bool = True) -> list[Topic]:
    """The topics that carry exactly one message per tick in a run."""
    topics = [JOINT_STATES, SETPOINT, CONTOUR_ERROR]
    if cross_coupled:
        topics.append(CC_CORRECTION)
    topics += [COMMANDS[a] for a in AXES]
    if simulated:
        topics += [DISTURBANCE, TRUE_POSITION]
    return topics


# Every topic of the contract by name.
CONTRACT_TOPICS: dict[str, Topic] = {t.name: t for t in (
    SETPOINT, JOINT_STATES, *COMMANDS.values(), CONTOUR_ERROR, CC_CORRECTION, DISTURBANCE,
    TRUE_POSITION, FAULT, ESTOP, CLOCK, RECORDER_READY, READY, SCENARIO, DIAGNOSTICS)}



def node_name_of(name: str) -> str:
    """The name a node uses for the contract topic `name` (relative, /clock global); a name
    outside the contract as it is."""
    t = CONTRACT_TOPICS.get(name)
    return t.node_name if t is not None else name


MILL_MSG_TYPES = ("Setpoint", "AxisCommand", "ContourError", "Fault")


# -- who publishes and subscribes what (the graph the plant waits for before tick 0) --------
@dataclass(frozen=True)
class NodeTopics:
    """The contract topics one node publishes and subscribes to."""

    publishes: tuple[Topic, ...]
    subscribes: tuple[Topic, ...]


ROLES = ("plant", "trajectory", "contour", "axis", "recorder")


def node_topics(role: str, cross_coupled: bool, simulated: bool = True) -> NodeTopics:
    """The topics of a node of `role` (one of ROLES; `axis`: one axis controller's, alike
    for every axis but for its command topic, which `axis_topics` gives)."""
    cc = (CC_CORRECTION,) if cross_coupled else ()
    truth = (DISTURBANCE, TRUE_POSITION) if simulated else ()
    if role == "plant":
        return NodeTopics((CLOCK, JOINT_STATES, *truth, FAULT, SCENARIO),
                          (*COMMANDS.values(), SETPOINT, ESTOP, RECORDER_READY, READY))
    if role == "trajectory":
        return NodeTopics((SETPOINT, READY), (JOINT_STATES, FAULT))
    if role == "contour":
        return NodeTopics((CONTOUR_ERROR, *cc, READY), (JOINT_STATES, SETPOINT))
    if role == "recorder":
        return NodeTopics((RECORDER_READY,),
                          (*tick_topics(cross_coupled, simulated), SCENARIO, FAULT, ESTOP))
    raise ValueError(f"unknown node role {role!r}; roles are {', '.join(ROLES)} "
                     "(axis controllers: axis_topics)")


def axis_topics(axis: str, cross_coupled: bool) -> NodeTopics:
    """The topics of the controller of `axis`."""
    cc = (CC_CORRECTION,) if cross_coupled else ()
    return NodeTopics((COMMANDS[axis], READY), (JOINT_STATES, SETPOINT, *cc))


def standard_graph(cross_coupled: bool, recorder: bool, simulated: bool = True
                   ) -> list[NodeTopics]:
    """The nodes of a run: plant, trajectory, contour node, three axis controllers and,
    with `recorder`, the recorder."""
    nodes = [node_topics(r, cross_coupled, simulated) for r in ("plant", "trajectory",
                                                                 "contour")]
    nodes += [axis_topics(a, cross_coupled) for a in AXES]
    if recorder:
        nodes.append(node_topics("recorder", cross_coupled, simulated))
    return nodes


def expected_endpoints(nodes: list[NodeTopics]) -> dict[str, tuple[int, int]]:
    """topic -> (publishers, subscriptions) of a graph of `nodes`."""
    out: dict[str, list[int]] = {}
    for n in nodes:
        for t in n.publishes:
            out.setdefault(t.name, [0, 0])[0] += 1
        for t in n.subscribes:
            out.setdefault(t.name, [0, 0])[1] += 1
    return {t: (p, s) for t, (p, s) in out.items()}


def period_ns(rate_hz: float) -> int:
    """The tick period in integer nanoseconds."""
    if not rate_hz > 0:
        raise ValueError(f"rate must be > 0 Hz, got {rate_hz}")
    return round(1e9 / rate_hz)


def stamp_ns(k: int, rate_hz: float, t0_ns: int = DEFAULT_T0_NS) -> int:
    """t_k in integer nanoseconds."""
    return t0_ns + k * period_ns(rate_hz)


def split_stamp(t_ns: int) -> tuple[int, int]:
    """(sec, nanosec) of a builtin_interfaces/Time."""
    return t_ns // 1_000_000_000, t_ns % 1_000_000_000


def msg_dir() -> Path:
    """Directory holding mill_msgs' .msg files (installed share/, or the source tree)."""
    candidates = []
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            candidates.append(Path(prefix) / "share" / "mill_msgs" / "msg")
    candidates.append(Path(sys.prefix) / "share" / "mill_msgs" / "msg")
    candidates.append(Path(__file__).resolve().parents[2] / "mill_msgs" / "msg")
    for c in candidates:
        if (c / "Setpoint.msg").is_file():
            return c
    raise FileNotFoundError("mill_msgs message definitions not found (is mill_msgs built?)")


def msg_definitions() -> dict[str, str]:
    """{'mill_msgs/msg/Setpoint': text, ...} for the project's message types."""
    d = msg_dir()
    return {f"mill_msgs/msg/{n}": (d / f"{n}.msg").read_text() for n in MILL_MSG_TYPES}
