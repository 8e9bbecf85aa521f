"""The thin ROS 2 layer shared by every node: QoS, message conversion, parameters, main().

Only node modules import this (it imports rclpy); the cores never do. Message builders take
the same Python floats the cores produce and the offline bag writer serializes, so a node
publishes exactly the bytes the offline simulator writes.

QoS (documented in the README): every per-tick contract topic is RELIABLE with
TRANSIENT_LOCAL durability and a KEEP_LAST history of 1000 samples. Reliable: lockstep needs
every sample; transient-local: a subscriber that matches a moment after the first sample
still gets it; depth 1000: a second of 1 kHz data in flight before anything is dropped
(lockstep has at most one tick in flight). The recorder subscribes with KEEP_ALL.
"""

from __future__ import annotations

import math
import os
import signal
import sys
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PointStamped, Vector3Stamped
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Header, String

from mill_common import contract as c
from mill_msgs.msg import AxisCommand, ContourError, Fault, Setpoint

__all__ = [
    "TICK_QOS", "LATCHED_QOS", "RECORDER_QOS", "ParameterError", "Params", "stamp_of",
    "header", "joint_state", "setpoint", "command", "contour", "vector3_stamped",
    "point_stamped", "fault", "clock", "string", "run_nodes", "main_for", "xyz",
    "JointStateOut", "SetpointOut", "CommandOut", "ContourOut", "Vector3StampedOut",
    "PointStampedOut", "ClockOut",
]

TICK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
RECORDER_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)

MSG_TYPES: dict[str, type] = {
    "mill_msgs/msg/Setpoint": Setpoint, "mill_msgs/msg/AxisCommand": AxisCommand,
    "mill_msgs/msg/ContourError": ContourError, "mill_msgs/msg/Fault": Fault,
    "sensor_msgs/msg/JointState": JointState, "geometry_msgs/msg/Vector3Stamped": Vector3Stamped,
    "geometry_msgs/msg/PointStamped": PointStamped, "std_msgs/msg/String": String,
    "std_msgs/msg/Bool": Bool,
    "rosgraph_msgs/msg/Clock": Clock,
}


def msg_type(topic: c.Topic) -> type:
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


# -- parameters ----------------------------------------------------------------------------
class ParameterError(ValueError):
    """A node parameter is invalid: one line, the node exits with status 2."""


class Params:
    """Declares typed, described, range-checked parameters and validates them at start."""

    def __init__(self, node: Node) -> None:
        self.node = node

    def _declare(self, name: str, default: Any, description: str, **kw: Any) -> Any:
        desc = ParameterDescriptor(description=description, **kw)
        try:
            value = self.node.declare_parameter(name, default, desc).value
        except Exception as exc:  # rclpy raises several types for bad overrides
            raise ParameterError(f"parameter {name}: {exc}") from None
        return value

    def string(self, name: str, default: str, description: str,
               choices: Sequence[str] | None = None) -> str:
        v = self._declare(name, default, description)
        if not isinstance(v, str):
            raise ParameterError(f"parameter {name}: expected a string, got {v!r}")
        if choices is not None and v not in choices:
            raise ParameterError(f"parameter {name}: {v!r} is not one of: {', '.join(choices)}")
        return v

    def number(self, name: str, default: float, description: str, lo: float = -math.inf,
               hi: float = math.inf, positive: bool = False) -> float:
        rng = FloatingPointRange(from_value=max(lo, -1e300), to_value=min(hi, 1e300), step=0.0)
        v = self._declare(name, float(default), description, floating_point_range=[rng])
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ParameterError(f"parameter {name}: expected a finite number, got {v!r}")
        if positive and not v > 0:
            raise ParameterError(f"parameter {name}: must be > 0, got {v:g}")
        if not lo <= v <= hi:
            raise ParameterError(f"parameter {name}: must be in [{lo:g}, {hi:g}], got {v:g}")
        return float(v)

    def integer(self, name: str, default: int, description: str, lo: int = 0,
                hi: int = 2**62) -> int:
        rng = IntegerRange(from_value=lo, to_value=hi, step=1)
        v = self._declare(name, int(default), description, integer_range=[rng])
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            raise ParameterError(f"parameter {name}: expected an integer in [{lo}, {hi}], "
                                 f"got {v!r}")
        return v

    def boolean(self, name: str, default: bool, description: str) -> bool:
        v = self._declare(name, bool(default), description)
        if not isinstance(v, bool):
            raise ParameterError(f"parameter {name}: expected true or false, got {v!r}")
        return v

    def axis(self) -> str:
        return self.string("axis", "x", "axis this node controls (x, y or z)", c.AXES)


# -- running -------------------------------------------------------------------------------
def make_executor():
    """rclpy's EventsExecutor (several times the throughput of SingleThreadedExecutor here)."""
    from rclpy.experimental import EventsExecutor

    return EventsExecutor()


RUNNER_PID_ENV = "MILL_RUNNER_PID"  # the graph runner's pid, in its nodes' environment


def run_nodes(factories: Sequence[Callable[[], Node]], until: Callable[[], bool] | None = None,
              args: Sequence[str] | None = None) -> int:
    """Init rclpy, build the nodes, spin until shutdown (SIGINT/SIGTERM) or `until()`.

    Returns the exit status: 0, or 2 after a one-line parameter/configuration error.
    """
    rclpy.init(args=list(args) if args is not None else None,
               signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    nodes: list[Node] = []
    stop = {"flag": False}
    runner = os.environ.get(RUNNER_PID_ENV, "")  # set by the graph runner for its nodes

    def on_signal(signum, frame):
        stop["flag"] = True

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        for f in factories:
            nodes.append(f())
    except (ParameterError, ValueError, FileNotFoundError) as exc:
        print(f"{_exe_name()}: error: {exc}", file=sys.stderr, flush=True)
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown()
        return 2
    executor = make_executor()
    for n in nodes:
        executor.add_node(n)
    try:
        spins = 0
        while not stop["flag"]:
            executor.spin_once(timeout_sec=0.05)
            spins += 1
            # a tick is about ten events: checking every eighth keeps the loop cheap
            if spins % 8 == 0 and until is not None and until():
                break
            if spins % 256 == 0 and not rclpy.ok():
                break
    finally:
        for n in nodes:
            closer = getattr(n, "on_shutdown", None)
            if closer is not None:
                closer()
        if runner and str(os.getppid()) != runner:
            # the runner died (its parent-death signal brought us here): the nodes have put
            # the machine safe and closed the bag; skip the slow DDS teardown, which can take
            # seconds on a loaded machine, so that no node outlives its runner by long
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(0)
        for n in nodes:
            executor.remove_node(n)
            n.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown()
        for s, h in old.items():
            signal.signal(s, h)
    return 0


def _exe_name() -> str:
    import os

    return os.path.basename(sys.argv[0]) if sys.argv and sys.argv[0] else "node"


def main_for(node_class: type, default_name: str | Callable[[list[str]], str]) -> int:
    """The body of a node executable's main(): parse --ros-args, build, spin."""
    args = sys.argv

    def factory() -> Node:
        name = default_name(args) if callable(default_name) else default_name
        return node_class(name)

    return run_nodes([factory], args=args)
