"""Axis controller nodes (`hinf_axis`, `pid_axis`): u_k from r_k - y_k (+ c_k).

Each computes when the measurement y_k, the setpoint r_k and, when cross-coupled, the
correction c_k stamped t_k have all arrived, and publishes /mill/<axis>/command stamped t_k.
The control law is the core's `AxisLaw`, the same object the offline loop steps. The
parameters are the node's schema (`mill_control.node_params`): with `controller_yaml` (a
scenario's `controller:` section, what `millctl run` passes) and `model` the node builds the
law with the offline loop's own builder (`specs.build_axis_law`: every controller type,
feedforward, internal models, excitation, the cross-coupling semantics); without it, from
the law parameters a user sets by hand (`controller_file`, `kp`, ...).
"""

from __future__ import annotations

import time
from typing import Any

from rclpy.node import Node

from mill_common import contract as c
from mill_common.diagnostics import PeriodTally, Status, controller_status
from mill_common.paramschema import Schema
from mill_common.tickjoin import TickJoin
from mill_common.wire import layouts
from mill_control.axis_law import AxisLaw
from mill_control.node_params import AXIS, hinf_axis_schema, pid_axis_schema, section_spec
from mill_control.pid import PidGains
from mill_control.specs import (
    ControllerSpec,
    HinfSpec,
    PidSpec,
    build_axis_controller,
    build_axis_law,
)
from mill_ros import messages as rm
from mill_ros import qos
from mill_ros.diagnostics_out import DiagnosticsOut
from mill_ros.inputs import raw_inputs
from mill_ros.params import declare, declare_one
from mill_ros.spin import main_for


class AxisControllerNode(Node):
    """Shared plumbing; subclasses name their schema and build their law's spec from it."""

    kind = "axis"

    def __init__(self, name: str, **kw) -> None:
        super().__init__(name, **kw)
        self.axis = declare_one(self, AXIS)  # first: the defaults of the gains depend on it
        self.index = c.AXES.index(self.axis)
        v = declare(self, self.schema(self.axis).without([AXIS.name]))
        rate = v["rate_hz"]
        self.cross_coupled = v["cross_coupled"]
        if v["controller_yaml"]:
            machine, spec = section_spec(v)
            self.law = build_axis_law(spec, self.axis, rate, machine)
            file = getattr(spec, "file", None)
            law = f"{spec.kind} law" + (f" of {file}" if file else "") + " (controller_yaml)"
        else:
            self.law = AxisLaw(build_axis_controller(self.make_spec(v), self.axis, rate,
                                                     v["command_limit_v"]))
            law = self.describe_law(v)
        names = ["y", "r"] + (["c"] if self.cross_coupled else [])
        self.join = TickJoin(names)
        self._out = rm.CommandOut()
        self.pub = self.create_publisher(rm.msg_type(c.COMMANDS[self.axis]),
                                         c.COMMANDS[self.axis].node_name, qos.TICK_QOS)
        # raw subscriptions: the stamp and the fields needed, read from the fixed CDR
        # layout (mill_common.wire) instead of building a typed message per tick
        self._js = layouts()[c.JOINT_STATES.name].unpacker("position")
        self._sp = layouts()[c.SETPOINT.name].unpacker("position", "velocity", "acceleration")
        self._cc = layouts()[c.CC_CORRECTION.name].unpacker("vector")
        inputs = [(c.JOINT_STATES, self._on_joint_states), (c.SETPOINT, self._on_setpoint)]
        if self.cross_coupled:
            inputs.append((c.CC_CORRECTION, self._on_cc_correction))
        self._inputs, self.inputs = raw_inputs(self, inputs)
        self._tally = PeriodTally()  # ticks and saturated ticks, for /diagnostics
        self.diagnostics = DiagnosticsOut(self, self._diagnostics)
        self.get_logger().info(f"axis {self.axis}, {law}, {rate:g} Hz"
                               + (", cross-coupled" if self.cross_coupled else ""))

    def _on_joint_states(self, data: bytes) -> None:
        v = self._js(data)
        self._input(v[0], "y", v[1 + self.index])

    def _on_setpoint(self, data: bytes) -> None:
        v = self._sp(data)  # t, position xyz, velocity xyz, acceleration xyz
        i = 1 + self.index
        self._input(v[0], "r", (v[i], v[i + 3], v[i + 6]))

    def _on_cc_correction(self, data: bytes) -> None:
        v = self._cc(data)
        self._input(v[0], "c", v[1 + self.index])

    def _diagnostics(self) -> list[Status]:
        period_ticks, period_sat = self._tally.close_period()
        return [controller_status(self.get_name(), self.axis, ticks=self._tally.total,
                                  period_ticks=period_ticks, period_saturated=period_sat,
                                  saturated_total=self._tally.flagged_total,
                                  waiting_s=self._tally.waiting_s(time.monotonic()))]

    @staticmethod
    def schema(axis: str) -> Schema:  # pragma: no cover - overridden
        raise NotImplementedError

    def make_spec(self, v: dict[str, Any]) -> ControllerSpec:  # pragma: no cover
        raise NotImplementedError

    def describe_law(self, v: dict[str, Any]) -> str:  # pragma: no cover
        raise NotImplementedError

    def _input(self, t: int, name: str, value) -> None:
        got = self.join.add(t, name, value)
        if got is None:
            return
        pos, vel, acc = got["r"]
        u, sat = self.law.step(pos, vel, acc, got["y"], got.get("c", 0.0))
        self._tally.add(time.monotonic(), bool(sat))
        self.publish_command(t, u, sat)

    def publish_command(self, t_ns: int, effort_v: float, saturated: bool) -> None:
        """Publish the command stamped t_ns (a hook: tests stand in a faulty controller)."""
        self.pub.publish(self._out(t_ns, effort_v, saturated))


class HinfAxisNode(AxisControllerNode):
    kind = "hinf"
    schema = staticmethod(hinf_axis_schema)

    def describe_law(self, v: dict[str, Any]) -> str:
        return (f"H-infinity controller file {v['controller_file']} ({v['discretization']}"
                + (", anti-windup" if v["anti_windup"] else "") + ")")

    def make_spec(self, v: dict[str, Any]) -> HinfSpec:
        return HinfSpec(file=v["controller_file"], discretization=v["discretization"],
                        reduce_above_rad_s=v["reduce_above_rad_s"] or None,
                        anti_windup=v["anti_windup"])


class PidAxisNode(AxisControllerNode):
    kind = "pid"
    schema = staticmethod(pid_axis_schema)

    def describe_law(self, v: dict[str, Any]) -> str:
        unit = v["gain_unit"]
        return (f"PID kp {v['kp']:g} ki {v['ki']:g} kd {v['kd']:g} {unit} (n {v['n']:g})"
                + (", anti-windup" if v["anti_windup"] else ""))

    def make_spec(self, v: dict[str, Any]) -> PidSpec:
        gains = PidGains.from_unit(v["kp"], v["ki"], v["kd"], v["n"], v["gain_unit"])
        return PidSpec({self.axis: gains}, None, v["anti_windup"], v["gain_unit"])


def hinf_main() -> int:
    return main_for(HinfAxisNode, "hinf_axis")


def pid_main() -> int:
    return main_for(PidAxisNode, "pid_axis")


__all__ = ["AxisControllerNode", "HinfAxisNode", "PidAxisNode", "hinf_main", "pid_main"]
