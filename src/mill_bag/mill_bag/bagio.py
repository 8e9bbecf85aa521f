"""rosbag2 (MCAP) writing and reading of the contract topics, through `rosbags` (no ROS).

Writing: `Encoder` serializes one tick's values exactly as rclpy publishes them (in the
padded wire form); `recording.BagRecorder` writes them (offline and in the recorder node).
Reading: `read_run` turns any run's bag (offline or graph) into per-tick numpy arrays.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mill_common import contract as c
from mill_common.console import UserError

if TYPE_CHECKING:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys.store import Msg, Typestore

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
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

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

    def header(self, t_ns: int) -> Msg:
        sec, nsec = c.split_stamp(t_ns)
        return self._Header(stamp=self._Time(sec=sec, nanosec=nsec), frame_id=c.FRAME_ID)

    def _v3(self, v: Sequence[float]) -> Msg:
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
    setpoint_acceleration: np.ndarray | None = None  # (N,3) m/s^2 (read only when asked)


class BagError(UserError):
    """A bag that cannot be read (truncated, empty, not MCAP, a bad metadata.yaml): one line."""


@contextlib.contextmanager
def readable(bagdir: Path) -> Iterator[None]:
    """Turn rosbags' read errors inside the block into one BagError line naming the bag."""
    from rosbags.highlevel import AnyReaderError
    from rosbags.rosbag2 import ReaderError

    try:
        yield
    except (AnyReaderError, ReaderError) as exc:
        hint = "" if (bagdir / "metadata.yaml").is_file() else "; no metadata.yaml"
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise BagError(f"cannot read bag {bagdir}: {first}{hint} (a killed recorder's bag: "
                       "millctl recover)") from None


def check_metadata(bagdir: Path) -> None:
    """A rosbag2 metadata.yaml that other tools can read too (the fast reader does not need
    it, a user's other tools do): refused with one BagError line otherwise."""
    import yaml

    from mill_bag.bagmeta import KEY, loader, plain_metadata

    try:
        text = (bagdir / "metadata.yaml").read_text(encoding="utf-8")
        if plain_metadata(text):  # the parser's events, no document built: what rosbag2 writes
            return
        doc = yaml.load(text, Loader=loader())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise BagError(f"cannot read bag {bagdir}: bad metadata.yaml: {first}") from None
    if not isinstance(doc, dict) or not isinstance(doc.get(KEY), dict):
        raise BagError(f"cannot read bag {bagdir}: metadata.yaml has no "
                       "rosbag2_bagfile_information")


def _deserialized(reader: AnyReader, raw: bytes, msgtype: str) -> Any:
    """A message of rosbags' dynamic types (fields by name: no static type to check)."""
    return reader.deserialize(raw, msgtype)


def scenario_text(bagdir: str | Path) -> str:
    """The /mill/scenario text of a bag ("" if none), without reading the other topics."""
    from rosbags.highlevel import AnyReader

    bagdir = Path(bagdir)
    if not (bagdir / "metadata.yaml").is_file():
        raise BagError(f"not a rosbag2 directory (no metadata.yaml): {bagdir}")
    with readable(bagdir), AnyReader([bagdir], default_typestore=typestore()) as reader:
        conns = [x for x in reader.connections if x.topic == c.SCENARIO.name]
        for conn, _, raw in reader.messages(connections=conns):
            return _deserialized(reader, raw, conn.msgtype).data
    return ""


def read_run(bagdir: str | Path, topics: Sequence[str] | None = None) -> RunData:
    """Read a run's bag written offline or by the graph recorder.

    `topics` limits what is read (the others read as NaN / None): /joint_states and
    /mill/scenario are always read. The project's own bags are read at array speed
    (`bagread`: numpy over the chunk payloads); any other bag (compressed, other layouts,
    no summary) through rosbags' AnyReader.
    """
    bagdir = Path(bagdir)
    if not (bagdir / "metadata.yaml").is_file():
        raise BagError(f"not a rosbag2 directory (no metadata.yaml): {bagdir}")
    check_metadata(bagdir)
    wanted = None if topics is None else {*topics, c.JOINT_STATES.name, c.SCENARIO.name}
    tables = _read_fast(bagdir, wanted)
    if tables is None:
        tables = _read_rosbags(bagdir, wanted)
    return _assemble(bagdir, *tables)


# per-tick topic -> (RunData column, layout field, component slice) for the tables
_COLUMNS: dict[str, list[tuple[str, str]]] = {
    c.SETPOINT.name: [("setpoint", "position"), ("setpoint_velocity", "velocity"),
                      ("tangent", "tangent"), ("setpoint_acceleration", "acceleration")],
    c.JOINT_STATES.name: [("measured", "position")],
    c.CONTOUR_ERROR.name: [("tracking", "tracking_error"), ("contour", "contour_error"),
                           ("contour_magnitude", "magnitude")],
    c.TRUE_POSITION.name: [("true_position", "point")],
    c.DISTURBANCE.name: [("disturbance", "vector")],
    c.CC_CORRECTION.name: [("cc_correction", "vector")],
    **{c.COMMANDS[a].name: [(f"effort_{a}", "effort"), (f"saturated_{a}", "saturated")]
       for a in c.AXES},
}
# topic -> {field: (N, k) array} with the log times (N,)
Tables = dict[str, tuple[np.ndarray, dict[str, np.ndarray]]]


def _read_fast(bagdir: Path, wanted: set[str] | None
               ) -> tuple[Tables, str, list[tuple[int, str, str, str]]] | None:
    """The tables by numpy over the MCAP chunks, or None if the bag is not of that kind."""
    from mill_bag.bagread import cdr_strings, index_mcap
    from mill_common.wire import LayoutMismatch, layout

    files = sorted(bagdir.glob("*.mcap"))
    if len(files) != 1:
        return None
    index = index_mcap(files[0])
    if index is None:
        return None
    tables: Tables = {}
    text = ""
    faults: list[tuple[int, str, str, str]] = []
    known = {t.name: t.msgtype for t in (c.tick_topics(True) + [c.SCENARIO, c.FAULT])}
    for topic, ch in index.channels.items():
        if wanted is not None and topic not in wanted:
            continue
        if topic not in known:
            continue
        if ch.msgtype != known[topic] or ch.encoding != "cdr":
            return None
        try:
            if topic == c.SCENARIO.name:
                if len(ch.offsets):
                    text = cdr_strings(index.payload(ch, 0), 1, False)[0]
            elif topic == c.FAULT.name:
                for i in range(len(ch.offsets)):
                    axis, code, detail = cdr_strings(index.payload(ch, i), 3, True)
                    faults.append((int(ch.times[i]), axis, code, detail))
            else:
                lay = layout(topic)
                values = None if lay is None else index.fields(ch, lay)
                if values is None:
                    return None
                if len(ch.times):
                    tables[topic] = (ch.times, values)
        except (LayoutMismatch, ValueError, UnicodeDecodeError):
            return None
    return tables, text, faults


def _read_rosbags(bagdir: Path, wanted: set[str] | None
                  ) -> tuple[Tables, str, list[tuple[int, str, str, str]]]:
    """The tables through rosbags' AnyReader (any bag it reads), message by message."""
    from rosbags.highlevel import AnyReader

    def xyz(v: Any) -> tuple[float, float, float]:
        return (v.x, v.y, v.z)

    fields = {
        c.SETPOINT.name: lambda m: {"position": xyz(m.position), "velocity": xyz(m.velocity),
                                    "tangent": xyz(m.tangent),
                                    "acceleration": xyz(m.acceleration)},
        c.JOINT_STATES.name: lambda m: {"position": tuple(m.position[:3])},
        c.CONTOUR_ERROR.name: lambda m: {"tracking_error": xyz(m.tracking_error),
                                         "contour_error": xyz(m.contour_error),
                                         "magnitude": (m.magnitude,)},
        c.TRUE_POSITION.name: lambda m: {"point": xyz(m.point)},
        c.DISTURBANCE.name: lambda m: {"vector": xyz(m.vector)},
        c.CC_CORRECTION.name: lambda m: {"vector": xyz(m.vector)},
        **{c.COMMANDS[a].name: lambda m: {"effort": (m.effort,), "saturated": (m.saturated,)}
           for a in c.AXES},
    }
    rows: dict[str, list[tuple[int, dict]]] = {}
    text = ""
    faults: list[tuple[int, str, str, str]] = []
    with readable(bagdir), AnyReader([bagdir], default_typestore=typestore()) as reader:
        conns = [x for x in reader.connections if wanted is None or x.topic in wanted]
        for conn, t_ns, raw in reader.messages(connections=conns):
            topic = conn.topic
            if topic == c.SCENARIO.name:
                if not text:
                    text = _deserialized(reader, raw, conn.msgtype).data
            elif topic == c.FAULT.name:
                m = _deserialized(reader, raw, conn.msgtype)
                faults.append((int(t_ns), m.axis, m.code, m.detail))
            elif topic in fields:
                rows.setdefault(topic, []).append(
                    (int(t_ns), fields[topic](reader.deserialize(raw, conn.msgtype))))
    tables: Tables = {}
    for topic, msgs in rows.items():
        times = np.array([t for t, _ in msgs], np.int64)
        names = msgs[0][1].keys()
        tables[topic] = (times, {k: np.array([f[k] for _, f in msgs], dtype=float)
                                 .reshape(len(msgs), -1) for k in names})
    return tables, text, faults


def _assemble(bagdir: Path, tables: Tables, text: str,
              faults: list[tuple[int, str, str, str]]) -> RunData:
    """RunData on the stamps of /joint_states (or /mill/setpoint); NaN where a topic has no
    message at a stamp."""
    base = tables.get(c.JOINT_STATES.name) or tables.get(c.SETPOINT.name)
    if base is None or not len(base[0]):
        raise BagError(f"{bagdir}: no {c.JOINT_STATES.name} or {c.SETPOINT.name} messages")
    t = base[0]
    stamps = t if len(t) < 2 or np.all(t[1:] > t[:-1]) else np.unique(t)
    n = len(stamps)
    cols: dict[str, np.ndarray] = {}
    for topic, (times, values) in tables.items():
        aligned = len(times) == n and np.array_equal(times, stamps)  # one message per tick
        if not aligned:
            pos = np.searchsorted(stamps, times)
            ok = pos < n
            ok[ok] = stamps[pos[ok]] == times[ok]
        for column, fname in _COLUMNS.get(topic, []):
            v = np.asarray(values[fname], dtype=float).reshape(len(times), -1)
            if aligned:
                cols[column] = v
                continue
            out = np.full((n, v.shape[1]), np.nan)
            out[pos[ok]] = v[ok]
            cols[column] = out
    def nan_if_absent(name: str) -> np.ndarray:
        return cols[name] if name in cols else np.full((n, 3), np.nan)

    effort = np.full((n, 3), np.nan)
    sat = np.zeros((n, 3), bool)
    for j, a in enumerate(c.AXES):
        if f"effort_{a}" in cols:
            effort[:, j] = cols[f"effort_{a}"][:, 0]
            s = cols[f"saturated_{a}"][:, 0]
            sat[:, j] = np.where(np.isnan(s), False, s != 0)
    mag = cols.get("contour_magnitude")
    return RunData(
        name=bagdir.name, scenario_text=text, stamps_ns=stamps.astype(np.int64),
        setpoint=nan_if_absent("setpoint"),
        setpoint_velocity=nan_if_absent("setpoint_velocity"),
        tangent=nan_if_absent("tangent"), measured=nan_if_absent("measured"),
        true_position=cols.get("true_position"), disturbance=cols.get("disturbance"),
        effort=effort, saturated=sat,
        tracking=nan_if_absent("tracking"), contour=nan_if_absent("contour"),
        contour_magnitude=mag[:, 0] if mag is not None else np.full(n, np.nan),
        cc_correction=cols.get("cc_correction"), faults=faults,
        setpoint_acceleration=cols.get("setpoint_acceleration"),
    )


def raw_messages(bagdir: str | Path) -> dict[str, list[tuple[int, bytes]]]:
    """Every message of a bag as (log time ns, serialized bytes), per topic, in log order.

    Every topic the bag has a connection for is a key, also when it holds no message."""
    from mill_bag.bagread import index_mcap

    files = sorted(Path(bagdir).glob("*.mcap"))
    index = index_mcap(files[0]) if len(files) == 1 else None
    if index is not None:
        try:
            return {topic: [(int(ch.times[i]), index.payload(ch, i))
                            for i in range(len(ch.times))]
                    for topic, ch in index.channels.items()}
        except ValueError:
            pass  # an index pointing elsewhere than at its messages: rosbags says what
    from rosbags.highlevel import AnyReader

    out: dict[str, list[tuple[int, bytes]]] = {}
    with readable(Path(bagdir)), AnyReader([Path(bagdir)], default_typestore=typestore()
                                           ) as reader:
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
