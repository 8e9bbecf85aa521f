"""`contour_error` node: tracking and contour error of each tick, and the CC correction.

Computes when y_k (/joint_states) and r_k (/mill/setpoint) stamped t_k have both arrived;
publishes /mill/contour_error and, when cross-coupled, /mill/cc_correction (V per axis for
the CC-PID; m per axis, a reference shift, for the internal-model cross-coupling). With the
`controller_yaml` and `model` parameters (what `millctl run` passes) the CC is built as the
offline loop builds it; without them, from the CC gain parameters
(`mill_control.node_params.CONTOUR_ERROR`).
Once a second, /diagnostics: its ticks and the largest contour error (mill_common.diagnostics).
"""

from __future__ import annotations

import time
from typing import Any

from rclpy.node import Node

from mill_common import contract as c
from mill_common.diagnostics import PeriodMax, PeriodTally, Status, contour_status
from mill_common.tickjoin import TickJoin
from mill_common.wire import layouts
from mill_control.contour import CrossCoupling
from mill_control.loops import ContourLoop
from mill_control.node_params import CONTOUR_ERROR, section_spec
from mill_control.pid import PidGains
from mill_control.specs import build_cross_coupling
from mill_ros import messages as rm
from mill_ros import qos
from mill_ros.diagnostics_out import DiagnosticsOut
from mill_ros.inputs import raw_inputs
from mill_ros.params import declare
from mill_ros.spin import main_for


class ContourErrorNode(Node):
    def __init__(self, name: str = "contour_error", **kw) -> None:
        super().__init__(name, **kw)
        v = declare(self, CONTOUR_ERROR)
        rate = v["rate_hz"]
        self.cross_coupled = v["cross_coupled"]
        self.cc: Any = None
        if v["controller_yaml"] and self.cross_coupled:
            machine, spec = section_spec(v)
            limit = min(machine.axes[a].command_limit_v for a in c.AXES)  # as offline
            self.cc = build_cross_coupling(spec, rate, limit, machine)
        elif self.cross_coupled:
            gains = PidGains.from_unit(v["kp"], v["ki"], v["kd"], v["n"], v["gain_unit"])
            self.cc = CrossCoupling(gains, rate, v["command_limit_v"])
        self.loop = ContourLoop(self.cc)
        self.join = TickJoin(("y", "r"))
        how = ("no cross-coupling" if not self.cross_coupled else
               "cross-coupling from controller_yaml" if v["controller_yaml"] else
               f"cross-coupling PID kp {v['kp']:g} ki {v['ki']:g} kd {v['kd']:g} "
               f"{v['gain_unit']}")
        self.get_logger().info(f"contour error, {how}, {rate:g} Hz")
        self._out, self._cc_out = rm.ContourOut(), rm.Vector3StampedOut()
        self.pub = self.create_publisher(rm.msg_type(c.CONTOUR_ERROR),
                                         c.CONTOUR_ERROR.node_name, qos.TICK_QOS)
        self.cc_pub = (self.create_publisher(rm.msg_type(c.CC_CORRECTION),
                                             c.CC_CORRECTION.node_name, qos.TICK_QOS)
                       if self.cross_coupled else None)
        # raw subscriptions decoded by the fixed CDR layouts (mill_common.wire)
        self._js = layouts()[c.JOINT_STATES.name].unpacker("position")
        self._sp = layouts()[c.SETPOINT.name].unpacker("position", "tangent")
        self._inputs, self.inputs = raw_inputs(
            self, [(c.JOINT_STATES, self._on_joint_states), (c.SETPOINT, self._on_setpoint)])
        self._tally = PeriodTally()  # ticks, for /diagnostics
        self._worst = PeriodMax()  # contour error magnitude (m)
        self.diagnostics = DiagnosticsOut(self, self._diagnostics)

    def _diagnostics(self) -> list[Status]:
        period_ticks, _ = self._tally.close_period()
        return [contour_status(self.get_name(), ticks=self._tally.total,
                               period_ticks=period_ticks, period_max_m=self._worst.close_period(),
                               max_m=self._worst.total, cross_coupled=self.cross_coupled,
                               waiting_s=self._tally.waiting_s(time.monotonic()))]

    def _on_joint_states(self, data: bytes) -> None:
        t, x, y, z = self._js(data)
        self._input(t, "y", (x, y, z))

    def _on_setpoint(self, data: bytes) -> None:
        t, px, py, pz, tx, ty, tz = self._sp(data)
        self._input(t, "r", ((px, py, pz), (tx, ty, tz)))

    def _input(self, t: int, name: str, value) -> None:
        got = self.join.add(t, name, value)
        if got is None:
            return
        pos, tan = got["r"]
        ce, corr = self.loop.step(pos, got["y"], tan)
        if corr is not None and self.cc_pub is not None:
            self.cc_pub.publish(self._cc_out(t, corr))
        self.pub.publish(self._out(t, ce.tracking, ce.contour, ce.magnitude))
        self._tally.add(time.monotonic())
        self._worst.add(ce.magnitude)


def main() -> int:
    return main_for(ContourErrorNode, "contour_error")
