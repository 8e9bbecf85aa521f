"""rosbag2 (MCAP) writing and reading of the contract topics, through `rosbags` (no ROS).

Writing: `Encoder` serializes one tick's values exactly as rclpy publishes them (in the
padded wire form); `recording.BagRecorder` writes them (offline and in the recorder node).
Reading: `read_run` turns any run's bag (offline or graph) into per-tick numpy arrays.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from mill_common import contract as c

__all__ = ["RunData", "read_run", "typestore", "Encoder", "wire_form", "raw_messages",
           "compare_bags"]


def wire_form(data: bytes | memoryview) -> bytes:
    """CDR bytes padded with zeros to a multiple of 4, as DDS delivers them between processes.

    RTPS carries serialized payloads in multiples of 4 bytes; within one process Fast DDS
    hands over the unpadded bytes. Bags store this one canonical form, so offline, composed
    and multi-process runs give byte-identical payloads (readers ignore the padding).
    """
    pad = -len(data) % 4
    return bytes(data) + b"\0" * pad if pad else bytes(data)


@lru_cache(maxsize=1)
def typestore() -> Typestore:
    """The Jazzy typestore with mill_msgs registered."""
    ts = get_typestore(Stores.ROS2_JAZZY)
    types: dict = {}
    for name, text in c.msg_definitions().items():
        types.update(get_types_from_msg(text, name))
    ts.register(types)
    return ts


class Encoder:
    """Serializes contract messages of one tick to CDR bytes (rosbags == rclpy bytes)."""

    def __init__(self) -> None:
        ts = typestore()
        self._ts = ts
        t = ts.types
        self._Time = t["builtin_interfaces/msg/Time"]
        self._Header = t["std_msgs/msg/Header"]
        self._Point = t["geometry_msgs/msg/Point"]
        self._Vector3 = t["geometry_msgs/msg/Vector3"]
        self._JointState = t["sensor_msgs/msg/JointState"]
        self._Setpoint = t["mill_msgs/msg/Setpoint"]
        self._AxisCommand = t["mill_msgs/msg/AxisCommand"]
        self._ContourError = t["mill_msgs/msg/ContourError"]
        self._Fault = t["mill_msgs/msg/Fault"]
        self._V3S = t["geometry_msgs/msg/Vector3Stamped"]
        self._PointStamped = t["geometry_msgs/msg/PointStamped"]
        self._String = t["std_msgs/msg/String"]
        self._empty = np.zeros(0, dtype=np.float64)

    def _ser(self, msg: object, msgtype: str) -> bytes:
        return wire_form(self._ts.serialize_cdr(msg, msgtype))

    def header(self, t_ns: int) -> object:
        sec, nsec = c.split_stamp(t_ns)
        return self._Header(stamp=self._Time(sec=sec, nanosec=nsec), frame_id=c.FRAME_ID)

    def _v3(self, v: Sequence[float]) -> object:
        return self._Vector3(x=v[0], y=v[1], z=v[2])

    def joint_state(self, t_ns: int, position: Sequence[float]) -> bytes:
        msg = self._JointState(header=self.header(t_ns), name=list(c.AXES),
                               position=np.array(position, dtype=np.float64),
                               velocity=self._empty, effort=self._empty)
        return self._ser(msg, c.JOINT_STATES.msgtype)

    def setpoint(self, t_ns: int, pos: Sequence[float], vel: Sequence[float],
                 acc: Sequence[float], tangent: Sequence[float]) -> bytes:
        msg = self._Setpoint(header=self.header(t_ns),
                             position=self._Point(x=pos[0], y=pos[1], z=pos[2]),
                             velocity=self._v3(vel), acceleration=self._v3(acc),
                             tangent=self._v3(tangent))
        return self._ser(msg, c.SETPOINT.msgtype)

    def command(self, t_ns: int, effort: float, saturated: bool) -> bytes:
        msg = self._AxisCommand(header=self.header(t_ns), effort=effort, saturated=saturated)
        return self._ser(msg, "mill_msgs/msg/AxisCommand")

    def contour(self, t_ns: int, tracking: Sequence[float], contour: Sequence[float],
                magnitude: float) -> bytes:
        msg = self._ContourError(header=self.header(t_ns), tracking_error=self._v3(tracking),
                                 contour_error=self._v3(contour), magnitude=magnitude)
        return self._ser(msg, c.CONTOUR_ERROR.msgtype)

    def vector3_stamped(self, t_ns: int, v: Sequence[float]) -> bytes:
        msg = self._V3S(header=self.header(t_ns), vector=self._v3(v))
        return self._ser(msg, "geometry_msgs/msg/Vector3Stamped")

    def point_stamped(self, t_ns: int, p: Sequence[float]) -> bytes:
        msg = self._PointStamped(header=self.header(t_ns),
                                 point=self._Point(x=p[0], y=p[1], z=p[2]))
        return self._ser(msg, c.TRUE_POSITION.msgtype)

    def fault(self, t_ns: int, axis: str, code: str, detail: str) -> bytes:
        msg = self._Fault(header=self.header(t_ns), axis=axis, code=code, detail=detail)
        return self._ser(msg, c.FAULT.msgtype)

    def string(self, text: str) -> bytes:
        return self._ser(self._String(data=text), c.SCENARIO.msgtype)


@dataclass
class RunData:
    """One run's per-tick arrays (SI units), indexed by tick k; rows where a topic had no
    message are NaN."""

    name: str
    scenario_text: str
    stamps_ns: np.ndarray  # (N,) int64
    setpoint: np.ndarray  # (N,3) m
    setpoint_velocity: np.ndarray
    tangent: np.ndarray
    measured: np.ndarray  # (N,3) m, joint_states
    true_position: np.ndarray | None  # (N,3) m, simulation only
    disturbance: np.ndarray | None
    effort: np.ndarray  # (N,3) V
    saturated: np.ndarray  # (N,3) bool
    tracking: np.ndarray  # (N,3) m
    contour: np.ndarray  # (N,3) m
    contour_magnitude: np.ndarray  # (N,) m
    cc_correction: np.ndarray | None  # (N,3) V
    faults: list[tuple[int, str, str, str]]  # (stamp, axis, code, detail)


def read_run(bagdir: str | Path, topics: Sequence[str] | None = None) -> RunData:
    """Read a run's bag written offline or by the graph recorder.

    `topics` limits what is deserialised (the others read as NaN / None): /joint_states and
    /mill/scenario are always read.
    """
    bagdir = Path(bagdir)
    if not (bagdir / "metadata.yaml").is_file():
        raise FileNotFoundError(f"not a rosbag2 directory (no metadata.yaml): {bagdir}")
    per_topic: dict[str, list[tuple[int, object]]] = {}
    with AnyReader([bagdir], default_typestore=typestore()) as reader:
        wanted = None if topics is None else {*topics, c.JOINT_STATES.name, c.SCENARIO.name}
        conns = [x for x in reader.connections if wanted is None or x.topic in wanted]
        for conn, t_ns, raw in reader.messages(connections=conns):
            per_topic.setdefault(conn.topic, []).append(
                (t_ns, reader.deserialize(raw, conn.msgtype)))
    scenario_msgs = per_topic.get(c.SCENARIO.name, [])
    text = scenario_msgs[0][1].data if scenario_msgs else ""
    base = per_topic.get(c.JOINT_STATES.name) or per_topic.get(c.SETPOINT.name)
    if not base:
        raise ValueError(f"{bagdir}: no {c.JOINT_STATES.name} or {c.SETPOINT.name} messages")
    stamps = np.array(sorted({t for t, _ in base}), dtype=np.int64)
    index = {int(t): i for i, t in enumerate(stamps)}
    n = len(stamps)

    def table(topic: str, fn, width: int = 3) -> np.ndarray | None:
        msgs = per_topic.get(topic)
        if not msgs:
            return None
        out = np.full((n, width), np.nan)
        for t, m in msgs:
            i = index.get(int(t))
            if i is not None:
                out[i] = fn(m)
        return out

    def xyz(v: object) -> tuple[float, float, float]:
        return (v.x, v.y, v.z)

    setpoint = table(c.SETPOINT.name, lambda m: xyz(m.position))
    vel = table(c.SETPOINT.name, lambda m: xyz(m.velocity))
    tan = table(c.SETPOINT.name, lambda m: xyz(m.tangent))
    measured = table(c.JOINT_STATES.name, lambda m: m.position[:3])
    effort = np.full((n, 3), np.nan)
    sat = np.zeros((n, 3), bool)
    for j, a in enumerate(c.AXES):
        for t, m in per_topic.get(c.COMMANDS[a].name, []):
            i = index.get(int(t))
            if i is not None:
                effort[i, j] = m.effort
                sat[i, j] = m.saturated
    ce = table(c.CONTOUR_ERROR.name,
               lambda m: (*xyz(m.tracking_error), *xyz(m.contour_error), m.magnitude), 7)
    nan3 = np.full((n, 3), np.nan)
    faults = [(int(t), m.axis, m.code, m.detail) for t, m in per_topic.get(c.FAULT.name, [])]
    return RunData(
        name=bagdir.name, scenario_text=text, stamps_ns=stamps,
        setpoint=setpoint if setpoint is not None else nan3.copy(),
        setpoint_velocity=vel if vel is not None else nan3.copy(),
        tangent=tan if tan is not None else nan3.copy(),
        measured=measured if measured is not None else nan3.copy(),
        true_position=table(c.TRUE_POSITION.name, lambda m: xyz(m.point)),
        disturbance=table(c.DISTURBANCE.name, lambda m: xyz(m.vector)),
        effort=effort, saturated=sat,
        tracking=ce[:, :3] if ce is not None else nan3.copy(),
        contour=ce[:, 3:6] if ce is not None else nan3.copy(),
        contour_magnitude=ce[:, 6] if ce is not None else np.full(n, np.nan),
        cc_correction=table(c.CC_CORRECTION.name, lambda m: xyz(m.vector)),
        faults=faults,
    )


def raw_messages(bagdir: str | Path) -> dict[str, list[tuple[int, bytes]]]:
    """Every message of a bag as (log time ns, serialized bytes), per topic, in log order.

    Every topic the bag has a connection for is a key, also when it holds no message."""
    out: dict[str, list[tuple[int, bytes]]] = {}
    with AnyReader([Path(bagdir)], default_typestore=typestore()) as reader:
        for conn in reader.connections:
            out.setdefault(conn.topic, [])
        for conn, t_ns, raw in reader.messages():
            out[conn.topic].append((t_ns, bytes(raw)))
    return out


def compare_bags(a: str | Path, b: str | Path, topics: Sequence[str]) -> list[str]:
    """Differences between two bags on `topics` (stamps and payload bytes); [] = identical.

    A topic that a bag does not record at all (no connection) is a difference, also when
    both bags lack it: the topics asked for are the contract, and a missing one is a fault
    of the run, not an agreement.
    """
    ma, mb = raw_messages(a), raw_messages(b)
    diffs = []
    for t in topics:
        missing = [name for name, m in (("first", ma), ("second", mb)) if t not in m]
        if missing:
            diffs.append(f"{t}: absent from the {' and the '.join(missing)} bag")
            continue
        xa, xb = ma[t], mb[t]
        if len(xa) != len(xb):
            diffs.append(f"{t}: {len(xa)} vs {len(xb)} messages")
            continue
        for i, ((ta, da), (tb, db)) in enumerate(zip(xa, xb)):
            if ta != tb or da != db:
                diffs.append(f"{t}: message {i} differs (log time {ta} vs {tb})")
                break
    return diffs
