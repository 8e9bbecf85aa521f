"""One scenario's closed loop as an object stepped tick by tick (no rclpy).

`ClosedLoop.step()` steps the nodes' role objects once, in the contract's order
(measurement y_k -> setpoint r_k -> contour error and, cross-coupled, the correction c_k ->
the three axis commands u_k -> the safety supervisor's checks -> the plant holds u_k), and
returns everything tick k publishes, its faults included.
The offline simulator and the controller manager (`manager_node`: one node that steps the
loop itself and publishes every contract topic) both step it, so their bags are equal.
"""

from __future__ import annotations

from typing import NamedTuple

from mill_common import contract as c
from mill_common.machine import MachineModel
from mill_control.loops import ContourLoop
from mill_control.specs import build_axis_law
from mill_plant.backends import SimBackend
from mill_plant.machine_side import MachineSide, machine_limits
from mill_plant.sim import MachineSim
from mill_sim.scenario import Scenario
from mill_trajectory.sampler import TrajectoryTable
from mill_trajectory.source import SetpointSource

__all__ = ["ClosedLoop", "Tick", "machine_side"]

Vec3 = tuple[float, float, float]
ZERO3: Vec3 = (0.0, 0.0, 0.0)


class Tick(NamedTuple):
    """What tick k publishes (SI units: m, m/s, m/s^2, V); a tuple: made every tick."""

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
    faults: list[tuple[int, str, str, str]]


def machine_side(scn: Scenario, plant: MachineModel | None = None) -> MachineSide:
    """The machine side of a loop without nodes: the simulator (of `plant`, default the
    scenario's machine) behind its backend, enabled as the plant node enables it, under the
    scenario's safety limits (no tick watchdog: lockstep)."""
    backend = SimBackend(MachineSim(plant or scn.machine, scn.rate_hz, scn.disturbance_table(),
                                    scn.delay_ticks, scn.input_load()))
    backend.open()
    backend.enable_amplifiers()
    backend.release_brake()
    limits = machine_limits(scn.machine, scn.safety.following_error_m)
    return MachineSide(backend, limits, scn.rate_hz, scn.t0_ns, scn.n_ticks,
                       scn.safety.lockstep_timeout_s)


class ClosedLoop:
    """The nodes' role objects of a scenario (`MachineSide`, `SetpointSource`,
    `ContourLoop`, three `AxisLaw`s), built and stepped in the graph's tick order.
    `plant`: the machine simulated, when it differs from `scn.machine` (robustness);
    `side`: a machine side built by the caller (its own backend and safety limits: the
    machine an experiment runs on), instead of the simulator of `plant`."""

    def __init__(self, scn: Scenario, plant: MachineModel | None = None,
                 side: MachineSide | None = None) -> None:
        rate = scn.rate_hz
        self.scenario = scn
        self.machine = side if side is not None else machine_side(scn, plant)
        self.source = SetpointSource(TrajectoryTable(scn.trajectory))
        limits = [scn.machine.axes[a].command_limit_v for a in c.AXES]
        self.axes = tuple(build_axis_law(scn.controller, a, rate, scn.machine) for a in c.AXES)
        self.contour = ContourLoop.from_spec(scn.controller, rate, min(limits), scn.machine)
        # the feedback laws' own step(e, c) where AxisLaw.step is exactly that (one frame
        # less per axis and tick); None: step the AxisLaw
        self._plain = (tuple(a.feedback.step for a in self.axes)
                       if all(a.plain for a in self.axes) else None)

    @property
    def k(self) -> int:
        """The next tick to step."""
        return self.machine.k

    @property
    def done(self) -> bool:
        return self.machine.k >= self.scenario.n_ticks

    def step(self) -> Tick:
        """Tick self.k, then advance to the next; a fault of this tick stops the setpoint."""
        m = self.machine
        k = m.k
        sample = m.sample()
        assert sample is not None and sample.truth is not None
        y = sample.measured
        sp = self.source.setpoint(k)
        pos, vel, acc, tan = sp
        m.note_setpoint(k, pos)
        ce, corr = self.contour.step(pos, y, tan)
        cc = corr if corr is not None else ZERO3
        if self._plain is not None:
            sx, sy, sz = self._plain
            cmds = (sx(pos[0] - y[0], cc[0]), sy(pos[1] - y[1], cc[1]), sz(pos[2] - y[2], cc[2]))
        else:
            cx, cy, cz = self.axes
            cmds = (cx.step(pos[0], vel[0], acc[0], y[0], cc[0]),
                    cy.step(pos[1], vel[1], acc[1], y[1], cc[1]),
                    cz.step(pos[2], vel[2], acc[2], y[2], cc[2]))
        faults = m.apply((cmds[0][0], cmds[1][0], cmds[2][0]))
        stamped = []
        if faults:
            self.source.stop(k)
            stamped = [(sample.t_ns, f.axis, f.code, f.detail) for f in faults]
        true, dist = sample.truth
        return Tick(k, sample.t_ns, true, dist, y, sp, ce.tracking,  # type: ignore[arg-type]
                    ce.contour, ce.magnitude, corr, cmds, stamped)

    def estop(self, active: bool) -> list[tuple[int, str, str, str]]:
        """The e-stop input between ticks (as the plant node's /mill/estop callback): its
        faults, stamped the last tick sampled, stop the setpoints as any fault does."""
        t_ns, faults = self.machine.estop(active)
        if faults:
            self.source.stop(max(self.machine.k - 1, 0))
        return [(t_ns, f.axis, f.code, f.detail) for f in faults]
