"""Axis controller nodes (`hinf_axis`, `pid_axis`): u_k from r_k - y_k (+ c_k).

Each computes when the measurement y_k, the setpoint r_k and, when cross-coupled, the
correction c_k stamped t_k have all arrived, and publishes /mill/<axis>/command stamped t_k.
The control law is the core's `AxisLaw`, the same object the offline loop steps. With the
`controller_yaml` parameter (the scenario's `controller:` section) and `model` (the machine
model file) the node builds it with the offline loop's own builder (feedforward, internal
models, the cross-coupling semantics); without it, from the individual gain parameters.
"""

from __future__ import annotations

import time
from typing import Any

from rclpy.node import Node

from mill_common import contract as c
from mill_common.diagnostics import PeriodTally, Status, controller_status
from mill_common.tickjoin import TickJoin
from mill_common.wire import layouts
from mill_control.axis_law import AxisLaw
from mill_control.excited import Excited
from mill_control.pid import GAIN_UNITS, PidGains
from mill_control.specs import (
    THESIS_PID,
    ControllerSpec,
    HinfSpec,
    PidSpec,
    build_axis_controller,
    build_axis_law,
    parse_controller_text,
)
from mill_ros import messages as rm
from mill_ros import qos
from mill_ros.diagnostics_out import DiagnosticsOut
from mill_ros.inputs import InputSubscription, InputWatch
from mill_ros.params import ParameterError, Params
from mill_ros.spin import main_for


def law_from_scenario_section(text: str, model: str, axis: str, rate_hz: float) -> AxisLaw:
    """The axis law of a scenario's `controller:` section (YAML) on the machine model file,
    built exactly as the offline loop builds it."""
    machine, spec = spec_from_scenario_section(text, model, rate_hz)
    return build_axis_law(spec, axis, rate_hz, machine)


def spec_from_scenario_section(text: str, model: str, rate_hz: float
                               ) -> tuple[Any, ControllerSpec]:
    """(machine, controller spec) of the `controller_yaml` and `model` parameters."""
    try:
        return parse_controller_text(text, model or None, rate_hz)
    except ValueError as exc:
        raise ParameterError(f"parameter controller_yaml: {exc}") from None


class AxisControllerNode(Node):
    """Shared plumbing; subclasses declare their law's parameters in `make_spec`."""

    kind = "axis"

    def __init__(self, name: str, **kw) -> None:
        super().__init__(name, **kw)
        p = Params(self)
        self.axis = p.axis()
        self.index = c.AXES.index(self.axis)
        rate = p.number("rate_hz", 1000.0, "control rate (Hz)", positive=True)
        limit = p.number("command_limit_v", 10.0, "command limit (V)", positive=True)
        self.cross_coupled = p.boolean(
            "cross_coupled", False, "wait for /mill/cc_correction and add it to the command")
        spec = self.make_spec(p)
        section = p.string("controller_yaml", "", "the scenario's controller section (YAML): "
                           "when given, the law is built from it and `model`, as offline")
        model = p.string("model", "", "machine model file for controller_yaml (empty: default)")
        excitation = p.string("excitation", "", "multisine added to the command (YAML of "
                              "mill_common.excitation.Multisine fields); empty = none")
        if section:
            self.law = law_from_scenario_section(section, model, self.axis, rate)
        else:
            feedback = build_axis_controller(spec, self.axis, rate, limit)
            if excitation:
                feedback = Excited(feedback, multisine_from_yaml(excitation).table())
            self.law = AxisLaw(feedback)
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
        self._inputs: list[InputSubscription] = []
        self._inputs.append(InputSubscription(
            self, rm.msg_type(c.JOINT_STATES), c.JOINT_STATES.node_name, self._on_joint_states,
            raw=True))
        self._inputs.append(InputSubscription(
            self, rm.msg_type(c.SETPOINT), c.SETPOINT.node_name, self._on_setpoint, raw=True))
        if self.cross_coupled:
            self._inputs.append(InputSubscription(
                self, rm.msg_type(c.CC_CORRECTION), c.CC_CORRECTION.node_name,
                self._on_cc_correction, raw=True))
        self._tally = PeriodTally()  # ticks and saturated ticks, for /diagnostics
        self.diagnostics = DiagnosticsOut(self, self._diagnostics)
        inputs = [c.JOINT_STATES, c.SETPOINT] + ([c.CC_CORRECTION] if self.cross_coupled else [])
        self.inputs = InputWatch(self, [t.node_name for t in inputs])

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

    def make_spec(self, p: Params):  # pragma: no cover - overridden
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

    def make_spec(self, p: Params) -> HinfSpec:
        reduce = p.number("reduce_above_rad_s", 0.0,
                          "DC-matched removal of modes above this (rad/s); 0 = none", lo=0.0)
        return HinfSpec(
            file=p.string("controller_file", "published_hinf",
                          "controller file (shipped name or path)"),
            discretization=p.string("discretization", "tustin", "tustin or zoh",
                                    ("tustin", "zoh")),
            reduce_above_rad_s=reduce if reduce > 0 else None,
            anti_windup=p.boolean("anti_windup", False, "conditioning anti-windup when clamped"),
        )


class PidAxisNode(AxisControllerNode):
    kind = "pid"

    def make_spec(self, p: Params) -> PidSpec:
        kp, ki, kd, n = THESIS_PID[self.axis]
        unit = p.string("gain_unit", "V/mm", "unit of the gains: V per m, mm or um of error",
                        tuple(GAIN_UNITS))
        gains = PidGains.from_unit(
            p.number("kp", kp, f"proportional gain ({unit})", lo=0.0),
            p.number("ki", ki, f"integral gain ({unit} per s)", lo=0.0),
            p.number("kd", kd, f"derivative gain ({unit} s)", lo=0.0),
            p.number("n", n, "derivative filter (rad/s)", positive=True), unit)
        aw = p.boolean("anti_windup", True, "conditional integration while clamped")
        axes = {a: gains for a in c.AXES}
        return PidSpec(axes, None, aw, unit)


def multisine_from_yaml(text: str):
    """A Multisine from the YAML mapping of its fields (as graph.plan writes it)."""
    import yaml

    from mill_common.excitation import Multisine

    try:
        fields: dict[str, Any] = yaml.safe_load(text)
        kwargs: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v
                                  for k, v in fields.items()}
        return Multisine(**kwargs)
    except (yaml.YAMLError, TypeError, ValueError, AttributeError) as exc:
        raise ParameterError(f"parameter excitation: {exc}") from None


def hinf_main() -> int:
    return main_for(HinfAxisNode, "hinf_axis")


def pid_main() -> int:
    return main_for(PidAxisNode, "pid_axis")


__all__ = ["AxisControllerNode", "HinfAxisNode", "PidAxisNode", "hinf_main", "pid_main"]
