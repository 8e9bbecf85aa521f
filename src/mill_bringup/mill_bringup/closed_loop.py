"""One scenario's closed loop as an object stepped tick by tick (no rclpy).

`ClosedLoop.step()` does what one round of the offline loop does (the contract's order:
measurement y_k -> setpoint r_k -> contour error and, cross-coupled, the correction c_k ->
the three axis commands u_k -> the plant holds u_k) and returns everything tick k publishes.
The offline simulator and the controller manager (`manager_node`: one node that steps the
loop itself and publishes every contract topic) both step it, so their bags are equal.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from mill_bringup.scenario import Scenario
from mill_common import contract as c
from mill_control.contour import contour_error
from mill_control.specs import build_axis_law, build_cross_coupling
from mill_plant.sim import MachineSim
from mill_trajectory.sampler import TrajectoryTable

__all__ = ["ClosedLoop", "Tick"]

Vec3 = tuple[float, float, float]
ZERO3: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Tick:
    """What tick k publishes (SI units: m, m/s, m/s^2, V)."""

    k: int
    t_ns: int
    true: Vec3
    disturbance: Vec3
    measured: Vec3
    setpoint: tuple[Vec3, Vec3, Vec3, Vec3]  # position, velocity, acceleration, tangent
    tracking: Vec3
    contour: Vec3
    magnitude: float
    cc: Vec3 | None  # the cross-coupling correction, cross-coupled runs only
    commands: tuple[tuple[float, bool], tuple[float, bool], tuple[float, bool]]
    faults: list[tuple[int, str, str, str]] = field(default_factory=list)


class ClosedLoop:
    """The cores of a scenario, built as the offline loop builds them."""

    def __init__(self, scn: Scenario) -> None:
        rate = scn.rate_hz
        self.scenario = scn
        self.sim = MachineSim(scn.machine, rate, scn.disturbance_table(), scn.delay_ticks,
                              scn.input_load())
        self.table = TrajectoryTable(scn.trajectory)
        limits = [scn.machine.axes[a].command_limit_v for a in c.AXES]
        self.axes = tuple(build_axis_law(scn.controller, a, rate, scn.machine) for a in c.AXES)
        self.cc = build_cross_coupling(scn.controller, rate, min(limits), scn.machine)
        self.k = 0
        self._period = c.period_ns(rate)

    @property
    def done(self) -> bool:
        return self.k >= self.scenario.n_ticks

    def step(self) -> Tick:
        """Tick self.k, then advance to the next."""
        k = self.k
        meas = self.sim.measure(k)
        y = meas.measured
        sp = self.table.setpoint(k)
        pos, vel, acc, tan = sp
        ce = contour_error(pos, y, tan)
        corr = self.cc.step(ce.contour) if self.cc is not None else None
        cc = corr if corr is not None else ZERO3
        cx, cy, cz = self.axes
        cmds = (cx.step(pos[0], vel[0], acc[0], y[0], cc[0]),
                cy.step(pos[1], vel[1], acc[1], y[1], cc[1]),
                cz.step(pos[2], vel[2], acc[2], y[2], cc[2]))
        self.sim.apply((cmds[0][0], cmds[1][0], cmds[2][0]))
        self.k = k + 1
        return Tick(k, self.scenario.t0_ns + k * self._period, meas.true, meas.disturbance, y,
                    sp, ce.tracking, ce.contour, ce.magnitude, corr, cmds)
