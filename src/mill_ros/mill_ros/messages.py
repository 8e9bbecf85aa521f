"""Messages of the contract topics: types, stamps, and builders from the cores' floats.

Message builders take the same Python floats the cores produce and the offline bag writer
serializes, so a node publishes exactly the bytes the offline simulator writes.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, Vector3Stamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Header, String

from mill_common import contract as c
from mill_msgs.msg import AxisCommand, ContourError, Fault, Setpoint

__all__ = [
    "MSG_TYPES", "msg_type", "stamp_of", "header", "joint_state", "setpoint", "command",
    "contour", "vector3_stamped", "point_stamped", "fault", "clock", "string", "xyz",
    "JointStateOut", "SetpointOut", "CommandOut", "ContourOut", "Vector3StampedOut",
    "PointStampedOut", "ClockOut",
]

MSG_TYPES: dict[str, type] = {
    "mill_msgs/msg/Setpoint": Setpoint, "mill_msgs/msg/AxisCommand": AxisCommand,
    "mill_msgs/msg/ContourError": ContourError, "mill_msgs/msg/Fault": Fault,
    "sensor_msgs/msg/JointState": JointState, "geometry_msgs/msg/Vector3Stamped": Vector3Stamped,
    "geometry_msgs/msg/PointStamped": PointStamped, "std_msgs/msg/String": String,
    "std_msgs/msg/Bool": Bool,
    "rosgraph_msgs/msg/Clock": Clock,
    "diagnostic_msgs/msg/DiagnosticArray": DiagnosticArray,
}


def msg_type(topic: c.Topic) -> type:
    """The rclpy message class of a contract topic."""
    return MSG_TYPES[topic.msgtype]


# -- messages ------------------------------------------------------------------------------
def stamp_of(msg: Any) -> int:
    """Header stamp in integer nanoseconds."""
    s = msg.header.stamp
    return s.sec * 1_000_000_000 + s.nanosec


def _time(t_ns: int) -> Time:
    sec, nsec = c.split_stamp(t_ns)
    return Time(sec=sec, nanosec=nsec)


def header(t_ns: int) -> Header:
    return Header(stamp=_time(t_ns), frame_id=c.FRAME_ID)


def xyz(v: Any) -> tuple[float, float, float]:
    return (v.x, v.y, v.z)


def joint_state(t_ns: int, position: Sequence[float]) -> JointState:
    """A fresh message (nodes publishing every tick use the *Out fillers below)."""
    return JointStateOut()(t_ns, position)


def setpoint(t_ns: int, pos: Sequence[float], vel: Sequence[float], acc: Sequence[float],
             tangent: Sequence[float]) -> Setpoint:
    return SetpointOut()(t_ns, pos, vel, acc, tangent)


def command(t_ns: int, effort: float, saturated: bool) -> AxisCommand:
    return CommandOut()(t_ns, effort, saturated)


def contour(t_ns: int, tracking: Sequence[float], contour_error: Sequence[float],
            magnitude: float) -> ContourError:
    return ContourOut()(t_ns, tracking, contour_error, magnitude)


def vector3_stamped(t_ns: int, v: Sequence[float]) -> Vector3Stamped:
    return Vector3StampedOut()(t_ns, v)


def point_stamped(t_ns: int, p: Sequence[float]) -> PointStamped:
    return PointStampedOut()(t_ns, p)


def fault(t_ns: int, axis: str, code: str, detail: str) -> Fault:
    return Fault(header=header(t_ns), axis=axis, code=code, detail=detail)


def clock(t_ns: int) -> Clock:
    return ClockOut()(t_ns)


def string(text: str) -> String:
    return String(data=text)


# -- reusable outgoing messages -------------------------------------------------------------
# Building a generated rclpy message costs about 10 us (its __init__ builds every default
# sub-message); filling one in place about 1 us. A node keeps one filler per publisher and
# publishes the returned message at once (rclpy serializes it during publish()).
def _fill_time(t: Time, t_ns: int) -> None:
    t.sec, t.nanosec = c.split_stamp(t_ns)


def _fill_v3(v: Any, xyz_: Sequence[float]) -> None:
    v.x, v.y, v.z = xyz_[0], xyz_[1], xyz_[2]


class _Out:
    def __init__(self, msg: Any) -> None:
        self.msg = msg
        msg.header.frame_id = c.FRAME_ID
        self._stamp = msg.header.stamp


class JointStateOut(_Out):
    def __init__(self) -> None:
        super().__init__(JointState(name=list(c.AXES)))

    def __call__(self, t_ns: int, position: Sequence[float]) -> JointState:
        _fill_time(self._stamp, t_ns)
        self.msg.position = list(position)
        return self.msg


class SetpointOut(_Out):
    def __init__(self) -> None:
        super().__init__(Setpoint())

    def __call__(self, t_ns: int, pos: Sequence[float], vel: Sequence[float],
                 acc: Sequence[float], tangent: Sequence[float]) -> Setpoint:
        m = self.msg
        _fill_time(self._stamp, t_ns)
        _fill_v3(m.position, pos)
        _fill_v3(m.velocity, vel)
        _fill_v3(m.acceleration, acc)
        _fill_v3(m.tangent, tangent)
        return m


class CommandOut(_Out):
    def __init__(self) -> None:
        super().__init__(AxisCommand())

    def __call__(self, t_ns: int, effort: float, saturated: bool) -> AxisCommand:
        _fill_time(self._stamp, t_ns)
        self.msg.effort = effort
        self.msg.saturated = saturated
        return self.msg


class ContourOut(_Out):
    def __init__(self) -> None:
        super().__init__(ContourError())

    def __call__(self, t_ns: int, tracking: Sequence[float], contour_error: Sequence[float],
                 magnitude: float) -> ContourError:
        m = self.msg
        _fill_time(self._stamp, t_ns)
        _fill_v3(m.tracking_error, tracking)
        _fill_v3(m.contour_error, contour_error)
        m.magnitude = magnitude
        return m


class Vector3StampedOut(_Out):
    def __init__(self) -> None:
        super().__init__(Vector3Stamped())

    def __call__(self, t_ns: int, v: Sequence[float]) -> Vector3Stamped:
        _fill_time(self._stamp, t_ns)
        _fill_v3(self.msg.vector, v)
        return self.msg


class PointStampedOut(_Out):
    def __init__(self) -> None:
        super().__init__(PointStamped())

    def __call__(self, t_ns: int, p: Sequence[float]) -> PointStamped:
        _fill_time(self._stamp, t_ns)
        _fill_v3(self.msg.point, p)
        return self.msg


class ClockOut:
    def __init__(self) -> None:
        self.msg = Clock()

    def __call__(self, t_ns: int) -> Clock:
        _fill_time(self.msg.clock, t_ns)
        return self.msg
