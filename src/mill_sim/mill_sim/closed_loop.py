"""One scenario's closed loop as an object stepped tick by tick (no rclpy).

`ClosedLoop.step()` steps the nodes' role objects once, in the contract's order
(measurement y_k -> setpoint r_k -> contour error and, cross-coupled, the correction c_k ->
the three axis commands u_k -> the safety supervisor's checks -> the plant holds u_k), and
returns everything tick k publishes, its faults included.
The offline simulator and the controller manager (`manager_node`: one node that steps the
loop itself and publishes every contract topic) both step it, so their bags are equal.
The machine side is the scenario's simulator, or any `mill_plant.backends.Backend` given
(the manager's `udp` backend: a DAQ, or the DAQ emulator process).
"""

from __future__ import annotations

from typing import NamedTuple

from mill_common import contract as c
from mill_common.machine import MachineModel
from mill_control.loops import ContourLoop
from mill_control.specs import build_axis_law
from mill_plant.backends import Backend, SimBackend
from mill_plant.machine_side import MachineSide, machine_limits
from mill_plant.sim import MachineSim
from mill_sim.scenario import Scenario
from mill_trajectory.sampler import TrajectoryTable
from mill_trajectory.source import SetpointSource

__all__ = ["ClosedLoop", "MachineLost", "Tick", "machine_side"]

Vec3 = tuple[float, float, float]
ZERO3: Vec3 = (0.0, 0.0, 0.0)
Fault4 = tuple[int, str, str, str]  # (stamp ns, axis, code, detail) of a published fault


class Tick(NamedTuple):
    """What tick k publishes (SI units: m, m/s, m/s^2, V); a tuple: made every tick."""

    k: int
    t_ns: int
    true: Vec3 | None  # the ground truth, None from hardware (no true position to publish)
    disturbance: Vec3
    measured: Vec3
    setpoint: tuple[Vec3, Vec3, Vec3, Vec3]  # position, velocity, acceleration, tangent
    tracking: Vec3
    contour: Vec3
    magnitude: float
    cc: Vec3 | None  # the cross-coupling correction, cross-coupled runs only
    commands: tuple[tuple[float, bool], tuple[float, bool], tuple[float, bool]]
    faults: list[Fault4]


class MachineLost(RuntimeError):
    """The machine side lost its backend at the read of a tick (a BACKEND fault): the tick
    has no sample; `faults` are the stamped faults to publish, and the loop is `done`."""

    def __init__(self, faults: list[Fault4]) -> None:
        super().__init__("; ".join(f"{code}: {detail}" for _, _, code, detail in faults))
        self.faults = faults


def machine_side(scn: Scenario, plant: MachineModel | None = None,
                 backend: Backend | None = None,
                 chunk_ticks: int | None = None) -> MachineSide:
    """The machine side of a loop without nodes, under the scenario's safety limits (no tick
    watchdog: the loop computes every command in time). `backend`: an opened backend,
    enabled here as the driver's activate enables it (BackendError if it refuses); default
    the simulator (of `plant`, default the scenario's machine; its disturbance evaluated
    `chunk_ticks` at a time, default whole chunks), enabled as the plant node enables it."""
    if backend is None:
        table = (scn.disturbance_table() if chunk_ticks is None
                 else scn.disturbance_table(chunk_ticks))
        backend = SimBackend(MachineSim(plant or scn.machine, scn.rate_hz, table,
                                        scn.delay_ticks, scn.input_load()))
        backend.open()
    backend.enable_amplifiers()  # first: the axis is held when the brake lets go
    backend.release_brake()
    limits = machine_limits(scn.machine, scn.safety.following_error_m)
    return MachineSide(backend, limits, scn.rate_hz, scn.t0_ns, scn.n_ticks,
                       scn.safety.lockstep_timeout_s)


class ClosedLoop:
    """The nodes' role objects of a scenario (`MachineSide`, `SetpointSource`,
    `ContourLoop`, three `AxisLaw`s), built and stepped in the graph's tick order.
    `plant`: the machine simulated, when it differs from `scn.machine` (robustness);
    `backend`, `chunk_ticks`: see `machine_side`; `side`: a machine side built by the
    caller (its own backend and safety limits: the machine an experiment runs on,
    `mill_sim.machine_runner`), instead of either."""

    def __init__(self, scn: Scenario, plant: MachineModel | None = None,
                 backend: Backend | None = None, chunk_ticks: int | None = None,
                 side: MachineSide | None = None) -> None:
        rate = scn.rate_hz
        self.scenario = scn
        self.machine = (side if side is not None
                        else machine_side(scn, plant, backend, chunk_ticks))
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
        """Every tick stepped, or the machine side stopped (its backend lost the hardware)."""
        return self.machine.k >= self.scenario.n_ticks or self.machine.done

    def step(self) -> Tick:
        """Tick self.k, then advance to the next; a fault of this tick stops the setpoint.
        MachineLost if the backend is lost at the read (a loss at the write is a fault of
        the tick, which is returned; the loop is `done` either way)."""
        m = self.machine
        k = m.k
        sample = m.sample()
        if sample is None:
            self.source.stop(max(k - 1, 0))
            raise MachineLost([(m.t_ns(k), f.axis, f.code, f.detail) for f in m.new_faults()])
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
        true, dist = sample.truth if sample.truth is not None else (None, ZERO3)  # hardware
        return Tick(k, sample.t_ns, true, dist, y, sp, ce.tracking,  # type: ignore[arg-type]
                    ce.contour, ce.magnitude, corr, cmds, stamped)

    def estop(self, active: bool) -> list[Fault4]:
        """The e-stop input between ticks (as the plant node's /mill/estop callback): its
        faults, stamped the last tick sampled, stop the setpoints as any fault does."""
        t_ns, faults = self.machine.estop(active)
        if faults:
            self.source.stop(max(self.machine.k - 1, 0))
        return [(t_ns, f.axis, f.code, f.detail) for f in faults]
