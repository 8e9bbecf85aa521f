"""The offline closed loop: the cores stepped tick by tick, exactly as the graph steps them.

Per tick k (the contract's order): plant measurement y_k -> setpoint r_k -> contour error
and, cross-coupled, the correction c_k -> each axis command u_k from r_k - y_k (+ c_k) ->
the plant holds u_k over one period. No rclpy here; the nodes call the same step functions.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from mill_bringup.bagio import RunData
from mill_bringup.runbag import write_run_bag
from mill_bringup.scenario import Scenario, stored_text
from mill_common import contract as c
from mill_control.contour import contour_error
from mill_control.specs import build_axis_law, build_cross_coupling
from mill_plant.model import MachineModel
from mill_plant.sim import MachineSim
from mill_trajectory.sampler import TrajectoryTable

__all__ = ["TickLog", "simulate", "write_bag"]

Vec3 = tuple[float, float, float]
ZERO3: Vec3 = (0.0, 0.0, 0.0)


@dataclass
class TickLog:
    """Everything one run publishes, tick by tick (SI units)."""

    scenario: Scenario
    true: list[Vec3] = field(default_factory=list)
    disturbance: list[Vec3] = field(default_factory=list)
    measured: list[Vec3] = field(default_factory=list)
    setpoint: list[tuple[Vec3, Vec3, Vec3, Vec3]] = field(default_factory=list)
    contour: list[tuple[Vec3, Vec3, float]] = field(default_factory=list)
    cc: list[Vec3] = field(default_factory=list)
    commands: list[tuple[tuple[float, bool], ...]] = field(default_factory=list)
    elapsed_s: float = 0.0
    start: int = 0  # the tick of the first row (a chunk of a long run starts later)

    def to_run_data(self) -> RunData:
        scn = self.scenario
        n = len(self.measured)
        sp = np.array(self.setpoint).reshape(n, 4, 3)
        ce = self.contour
        cmd = self.commands
        return RunData(
            name=scn.name, scenario_text=stored_text(scn),
            stamps_ns=np.array([c.stamp_ns(k, scn.rate_hz, scn.t0_ns)
                                for k in range(self.start, self.start + n)], dtype=np.int64),
            setpoint=sp[:, 0], setpoint_velocity=sp[:, 1], tangent=sp[:, 3],
            measured=np.array(self.measured), true_position=np.array(self.true),
            disturbance=np.array(self.disturbance),
            effort=np.array([[u for u, _ in row] for row in cmd]),
            saturated=np.array([[s for _, s in row] for row in cmd]),
            tracking=np.array([t for t, _, _ in ce]), contour=np.array([e for _, e, _ in ce]),
            contour_magnitude=np.array([m for _, _, m in ce]),
            cc_correction=np.array(self.cc) if self.cc else None, faults=[],
            setpoint_acceleration=sp[:, 2],
        )


CHUNK_TICKS = 20_000  # ticks per chunk handed to `on_chunk` (bounded memory for long runs)


def simulate(scn: Scenario, progress: Callable[[int, int], None] | None = None,
             on_chunk: Callable[[TickLog], None] | None = None,
             chunk_ticks: int = CHUNK_TICKS, plant: MachineModel | None = None) -> TickLog:
    """Run the scenario's closed loop for its n_ticks; return what each tick published.

    With `on_chunk`, the log is handed over every `chunk_ticks` ticks (and at the end) and
    started afresh, so a long run holds one chunk at a time; the returned log is then the
    last chunk (with the run's elapsed time). `plant`: the machine simulated, when it
    differs from the model the controllers are designed on (`scn.machine`): plant
    variations for robustness studies."""
    rate = scn.rate_hz
    sim = MachineSim(plant or scn.machine, rate, scn.disturbance_table(), scn.delay_ticks,
                     scn.input_load())
    table = TrajectoryTable(scn.trajectory)
    limits = [scn.machine.axes[a].command_limit_v for a in c.AXES]
    cx, cy, cz = (build_axis_law(scn.controller, a, rate, scn.machine) for a in c.AXES)
    cc = build_cross_coupling(scn.controller, rate, min(limits), scn.machine)
    log = TickLog(scn)
    step_every = max(1, scn.n_ticks // 20)
    t_start = time.perf_counter()
    for k in range(scn.n_ticks):
        meas = sim.measure(k)
        y = meas.measured
        pos, vel, acc, tan = table.setpoint(k)
        ce = contour_error(pos, y, tan)
        corr = cc.step(ce.contour) if cc is not None else ZERO3
        cmds = (cx.step(pos[0], vel[0], acc[0], y[0], corr[0]),
                cy.step(pos[1], vel[1], acc[1], y[1], corr[1]),
                cz.step(pos[2], vel[2], acc[2], y[2], corr[2]))
        sim.apply((cmds[0][0], cmds[1][0], cmds[2][0]))
        log.true.append(meas.true)
        log.disturbance.append(meas.disturbance)
        log.measured.append(y)
        log.setpoint.append((pos, vel, acc, tan))
        log.contour.append((ce.tracking, ce.contour, ce.magnitude))
        if cc is not None:
            log.cc.append(corr)
        log.commands.append(cmds)
        if progress is not None and k % step_every == 0:
            progress(k, scn.n_ticks)
        if on_chunk is not None and len(log.measured) >= chunk_ticks:
            on_chunk(log)
            log = TickLog(scn, start=k + 1)
    if on_chunk is not None and log.measured:
        on_chunk(log)
    log.elapsed_s = time.perf_counter() - t_start
    if progress is not None:
        progress(scn.n_ticks, scn.n_ticks)
    return log


def write_bag(path, log: TickLog) -> None:
    """Write the run as a rosbag2 MCAP directory at `path` (which must not exist)."""
    write_run_bag(path, log.to_run_data(), log.scenario.t0_ns)
