"""The offline closed loop: the cores stepped tick by tick, exactly as the graph steps them.

Per tick k (the contract's order): plant measurement y_k -> setpoint r_k -> contour error
and, cross-coupled, the correction c_k -> each axis command u_k from r_k - y_k (+ c_k) ->
the safety supervisor's checks of tick k -> the plant holds u_k over one period. Each step
is a role object the corresponding node calls (`MachineSide`, `SetpointSource`,
`ContourLoop`, `AxisLaw`; stepped by `closed_loop.ClosedLoop`, as the controller manager
steps them), so an offline run trips, holds and records faults as a lockstep graph run does.
No rclpy here.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from itertools import chain

import numpy as np

from mill_bag.bagio import RunData
from mill_bag.runbag import write_run_bag
from mill_common import contract as c
from mill_common.gcpause import gc_paused
from mill_common.machine import MachineModel
from mill_sim.closed_loop import ClosedLoop, Tick
from mill_sim.scenario import Scenario, stored_text

__all__ = ["TickLog", "simulate", "write_bag"]

Vec3 = tuple[float, float, float]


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
    faults: list[tuple[int, str, str, str]] = field(default_factory=list)  # t_ns, axis, code, text
    safe_state: dict | None = None  # the machine side's enable/brake/output figures at the end
    elapsed_s: float = 0.0
    start: int = 0  # the tick of the first row (a chunk of a long run starts later)

    @classmethod
    def of_ticks(cls, scn: Scenario, ticks: list[Tick], start: int) -> TickLog:
        """The log of consecutive ticks from tick `start` (one transpose, no per-tick
        appends)."""
        log = cls(scn, start=start)
        if not ticks:
            return log
        with gc_paused():  # n new tuples beside the n kept ticks
            _, _, true, dist, meas, sp, tracking, contour, mag, cc, cmds, faults = zip(*ticks)
            log.true, log.disturbance, log.measured = list(true), list(dist), list(meas)
            log.setpoint, log.commands = list(sp), list(cmds)
            log.contour = list(zip(tracking, contour, mag))
            log.cc = [v for v in cc if v is not None]
            log.faults = [f for fs in faults if fs for f in fs]
        return log

    def to_run_data(self) -> RunData:
        scn = self.scenario
        n = len(self.measured)
        sp = _floats(chain.from_iterable(self.setpoint), n, 4, 3)
        ce = self.contour
        axes = len(self.commands[0]) if n else 3
        cmd = _floats(chain.from_iterable(self.commands), n, axes, 2)  # (u, saturated) per axis
        return RunData(
            name=scn.name, scenario_text=stored_text(scn),
            stamps_ns=c.stamp_ns(self.start, scn.rate_hz, scn.t0_ns)
            + c.period_ns(scn.rate_hz) * np.arange(n, dtype=np.int64),
            setpoint=sp[:, 0], setpoint_velocity=sp[:, 1], tangent=sp[:, 3],
            measured=_floats(self.measured, n, 3), true_position=_floats(self.true, n, 3),
            disturbance=_floats(self.disturbance, n, 3),
            effort=cmd[:, :, 0], saturated=cmd[:, :, 1] != 0.0,
            tracking=_floats((t for t, _, _ in ce), n, 3),
            contour=_floats((e for _, e, _ in ce), n, 3),
            contour_magnitude=np.fromiter((m for _, _, m in ce), float, n),
            cc_correction=np.array(self.cc) if self.cc else None,
            faults=list(self.faults), setpoint_acceleration=sp[:, 2],
        )


def _floats(rows: Iterable[tuple[float, ...]], n: int, *shape: int) -> np.ndarray:
    """n rows of `shape` floats each as one (n, *shape) array (np.fromiter over the flat
    values: about three times np.array's speed on tuples)."""
    return np.fromiter(chain.from_iterable(rows), float, n * int(np.prod(shape))).reshape(
        n, *shape)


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
    loop = ClosedLoop(scn, plant)
    n = scn.n_ticks
    step_every = max(1, n // 20)
    per_chunk = chunk_ticks if on_chunk is not None else n
    ticks: list[Tick] = []
    start = 0
    step, keep = loop.step, ticks.append
    t_start = time.perf_counter()
    while not loop.done:
        # up to the next progress report or chunk end without a check per tick
        k = loop.k
        stop = min(n, k - k % step_every + step_every, start + per_chunk)
        if progress is not None and k % step_every == 0:
            progress(k, n)
        with gc_paused():  # the kept ticks are millions of tuples and no cycles
            for _ in range(k, stop):
                keep(step())
        if on_chunk is not None and len(ticks) >= chunk_ticks:
            on_chunk(TickLog.of_ticks(scn, ticks, start))
            start += len(ticks)
            ticks.clear()
    log = TickLog.of_ticks(scn, ticks, start)
    if on_chunk is not None and ticks:
        on_chunk(log)
    log.elapsed_s = time.perf_counter() - t_start
    log.safe_state = loop.machine.safe_state_figures()
    if progress is not None:
        progress(scn.n_ticks, scn.n_ticks)
    return log


def write_bag(path, log: TickLog) -> None:
    """Write the run as a rosbag2 MCAP directory at `path` (which must not exist)."""
    write_run_bag(path, log.to_run_data(), log.scenario.t0_ns)
