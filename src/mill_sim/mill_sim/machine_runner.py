"""The machine experiments run on: the one holder of the machine that commissioning sees.

Commissioning designs its experiments from data and learns the machine only from what they
record; it holds a `Machine` and nothing else of it. A `Machine` states its `interface`
(what a drive's configuration says: control rate, command limits, travel, encoder
resolution; no dynamics) and runs an `Experiment` (a scenario text without `machine:` and
`disturbance:`: those are the machine's) into a bag, returning its `Record` (applied
commands, encoder readings, setpoints, faults).

On the simulated machine every experiment starts at rest at its start position; a machine
that keeps its state (behind a backend: a DAQ) is first brought back to the experiment's
start and settled there by the experiment's holding law (`Experiment.hold_v_per_m`, a
return of its own with its own bag). Every experiment runs under every trip of the safety
supervisor (`mill_plant.safety`): the command limits, NaN commands, the following error of the
scenario's `safety:` section and the travel, narrowed to the experiment's safe box (start
+- `box_m` on every axis); the simulated machine steps in lockstep with its laws (no
command is late: a machine in real time adds the watchdog). A fault ends the experiment at
that tick; its bag is kept.

`BackendMachine`: any `mill_plant.backends.Backend` (made per experiment) under the
offline loop's role objects (`closed_loop.ClosedLoop` over a `MachineSide` of its own);
with a `UdpBackend` it reaches a DAQ. `SimulatedMachine`: a machine-model file
(`mill_common.machine`) and a disturbance list in the scenario `disturbance:` syntax behind
a `SimBackend`; its disturbance runs on the machine's clock (each experiment starts where
the last one ended).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import yaml

from mill_common.config import ConfigError
from mill_common.console import finite_or_none
from mill_common.contract import AXES
from mill_common.machine import MachineModel, load_machine_model
from mill_plant.backends import Backend
from mill_plant.disturbance import DisturbanceTable, Term, parse_disturbance_text
from mill_plant.safety import SafetyLimits

__all__ = ["Interface", "Experiment", "Record", "Machine", "BackendMachine",
           "SimulatedMachine", "return_text", "p_law_gains", "p_law"]

Vec3 = tuple[float, float, float]

RETURN_FEED_MM_S = 2.0  # the return to an experiment's start: slow, so a weak P law follows
RETURN_ACCEL_MM_S2 = 20.0
RETURN_JERK_MM_S3 = 400.0
RETURN_SETTLE_S = 0.5  # held at the start before the experiment (s)
RETURN_TOLERANCE_M = 1e-6  # a machine that has not run and reads this near its start stays
P_LAW_FILTER_RAD_S = 100.0  # the PID's derivative filter of a P law (unused by it; stated)


def p_law_gains(gains_v_per_m: Mapping[str, float]) -> dict[str, dict[str, float]]:
    """The scenario's per-axis PID gains of P laws (`gains_v_per_m`: V/m per axis)."""
    return {a: {"kp": float(gains_v_per_m[a]), "ki": 0.0, "kd": 0.0, "n": P_LAW_FILTER_RAD_S}
            for a in AXES}


def p_law(gains_v_per_m: Mapping[str, float]) -> dict[str, Any]:
    """The scenario `controller:` of P laws holding every axis (V/m per axis), anti-windup
    on."""
    return {"type": "pid", "gain_unit": "V/m", "axes": p_law_gains(gains_v_per_m),
            "anti_windup": True}


@dataclass(frozen=True)
class Interface:
    """What the machine's drive configuration states (SI): no dynamics."""

    rate_hz: float
    command_limit_v: Vec3
    travel_min_m: Vec3
    travel_max_m: Vec3
    encoder_resolution_m: Vec3


@dataclass(frozen=True)
class Experiment:
    """A scenario text to run on the machine (no `machine:`, no `disturbance:`), inside the
    safe box start +- `box_m` (m) on every axis (None: the machine's travel).

    `hold_v_per_m`: the P law (V/m per axis) that, on a machine that keeps its state from
    one experiment to the next, first brings the axes to the experiment's start and holds
    them there to settle (None: the experiment starts wherever the machine is) for
    `settle_s` (None: the machine's default)."""

    name: str
    text: str
    box_m: float | None = None
    hold_v_per_m: Mapping[str, float] | None = None
    settle_s: float | None = None


@dataclass
class Record:
    """What one experiment recorded, per tick (SI: V, m); `faults` as the bag's summary."""

    name: str
    rate_hz: float
    effort: np.ndarray  # (n, 3) V: the commands the machine applied
    measured: np.ndarray  # (n, 3) m: the encoder readings
    setpoint: np.ndarray  # (n, 3) m
    bag: Path | None
    faults: list[dict[str, Any]] = field(default_factory=list)
    metrics: dict[str, Any] = field(default_factory=dict)
    started_s: float = 0.0  # the machine's time when it started (s)

    @property
    def n_ticks(self) -> int:
        return len(self.effort)

    @property
    def seconds(self) -> float:
        """Machine time the experiment took (s)."""
        return self.n_ticks / self.rate_hz


class Machine(Protocol):
    """The target of commissioning (the simulated machine, or one behind the udp backend)."""

    @property
    def interface(self) -> Interface: ...

    @property
    def elapsed_s(self) -> float:
        """Machine time used so far (s)."""
        ...

    def run(self, experiment: Experiment, bag: Path | None,
            progress: Callable[[int, int], None] | None = None) -> Record: ...


class _ClockTable(DisturbanceTable):
    """A disturbance table read from tick `offset` of the machine's clock on."""

    def __init__(self, terms: list[Term], rate_hz: float, n_ticks: int, seed: int,
                 offset: int) -> None:
        super().__init__(terms, rate_hz, offset + n_ticks, seed)
        self.offset = offset

    def at(self, k: int) -> tuple[float, float, float]:
        return super().at(k + self.offset)


class BackendMachine:
    """A machine behind a `mill_plant.backends.Backend`: `backend(scn, start_tick)` returns
    an opened backend for one experiment (the `udp` one reaches a DAQ, or the DAQ emulator;
    `start_tick`: the machine's clock), `config` is the drive's configuration as a machine
    model (command limits, encoders, travel; its transfer functions are not used: the
    experiments' laws take the command limits from it; `scn` is None for a session that only
    reads the encoders). Each run enables the amplifiers, releases the brake, steps the
    scenario's role objects over a `MachineSide` with the safe box's limits, and closes the
    backend. `keeps_state`: the machine stays where an experiment left it (a return to the
    start precedes each experiment with a holding law, settled `settle_s`)."""

    def __init__(self, config: MachineModel, backend: Callable[[Any, int], Backend],
                 rate_hz: float = 1000.0, keeps_state: bool = True,
                 settle_s: float = RETURN_SETTLE_S) -> None:
        self._model = config
        self._backend = backend
        self.keeps_state = bool(keeps_state)
        self.settle_s = float(settle_s)
        self.returns: list[Record] = []  # the returns to the start that ran
        ax = [config.axes[a] for a in AXES]
        self._interface = Interface(
            float(rate_hz), tuple(a.command_limit_v for a in ax),  # type: ignore[arg-type]
            tuple(a.travel_min_m for a in ax), tuple(a.travel_max_m for a in ax),  # type: ignore[arg-type]
            tuple(a.encoder_resolution_m for a in ax))  # type: ignore[arg-type]
        self._clock = 0  # ticks of machine time used

    @property
    def interface(self) -> Interface:
        return self._interface

    @property
    def elapsed_s(self) -> float:
        return self._clock / self._interface.rate_hz

    def _scenario(self, experiment: Experiment) -> Any:
        from mill_sim.scenario import parse_scenario

        doc = yaml.safe_load(experiment.text) or {}
        for key in ("disturbance",):
            if key in doc:
                raise ConfigError(f"{experiment.name}: an experiment states no {key} (the "
                                  "machine's is applied)")
        if float(doc.get("rate_hz", self._interface.rate_hz)) != self._interface.rate_hz:
            raise ConfigError(f"{experiment.name}: rate_hz must be the machine's "
                              f"{self._interface.rate_hz:g} Hz")
        # the controllers' model: the text's (a design model), else the machine's own
        # (the experiments' laws need its command limits only); the file is not read again
        return parse_scenario(experiment.text, experiment.name, machine=self._model)

    def _limits(self, scn: Any, box_m: float | None) -> SafetyLimits:
        """The supervisor's limits: the machine's command limits and travel, the latter
        narrowed to start +- box_m; the scenario's following error."""
        fe = scn.safety.following_error_m or None
        lo, hi = list(self._interface.travel_min_m), list(self._interface.travel_max_m)
        if box_m is not None:
            start = np.asarray(scn.trajectory.position[0], float)
            lo = [max(v, s - box_m) for v, s in zip(lo, start)]
            hi = [min(v, s + box_m) for v, s in zip(hi, start)]
        return SafetyLimits(self._interface.command_limit_v, (fe, fe, fe) if fe else None,
                            tuple(lo), tuple(hi))  # type: ignore[arg-type]

    def run(self, experiment: Experiment, bag: Path | None,
            progress: Callable[[int, int], None] | None = None) -> Record:
        """Run the experiment into the bag directory `bag` (must not exist; None: no bag, a
        dry run). On a machine that keeps its state, an experiment with a holding law is
        preceded by a return to its start (its own session and bag, `<bag>_return`): the
        record of a return that tripped is returned instead of the experiment's."""
        scn = self._scenario(experiment)
        if self.keeps_state and experiment.hold_v_per_m is not None:
            back = self._return_to_start(experiment, scn, bag)
            if back is not None and back.faults:
                return back
        return self._run_scenario(scn, experiment.name, experiment.box_m, bag, progress)

    def position_m(self) -> Vec3:
        """The encoders' reading now (m), in a session of its own (amplifiers off, brake
        on: nothing moves)."""
        backend = self._backend(None, self._clock)
        try:
            return backend.read_encoders(0)
        finally:
            backend.close()

    def _return_to_start(self, experiment: Experiment, scn: Any, bag: Path | None
                         ) -> Record | None:
        """A line from where the encoders read to the experiment's start at
        RETURN_FEED_MM_S, then `settle_s` of holding there, under the experiment's holding
        law and following error (the machine's travel as the box); None when the machine
        has not run yet and reads within RETURN_TOLERANCE_M of the start."""
        start = np.asarray(scn.trajectory.position[0], float)
        here = np.asarray(self.position_m(), float)
        if self._clock == 0 and np.all(np.abs(here - start) <= RETURN_TOLERANCE_M):
            return None
        name = f"{experiment.name}_return"
        text = return_text(name, tuple(here), tuple(start), experiment.hold_v_per_m,  # type: ignore[arg-type]
                           self.settle_s if experiment.settle_s is None else experiment.settle_s,
                           scn.rate_hz, scn.safety.following_error_m)
        back = self._run_scenario(self._scenario(Experiment(name, text)), name, None,
                                  None if bag is None else bag.with_name(bag.name + "_return"))
        self.returns.append(back)
        return back

    def _run_scenario(self, scn: Any, name: str, box_m: float | None, bag: Path | None,
                      progress: Callable[[int, int], None] | None = None) -> Record:
        """Step the scenario over the backend from its tick 0 to its end or first fault."""
        from mill_bag.runbag import write_run_bag
        from mill_plant.machine_side import MachineSide
        from mill_sim.closed_loop import ClosedLoop
        from mill_sim.metrics import run_metrics
        from mill_sim.offline import TickLog

        rate = scn.rate_hz
        n = scn.n_ticks
        backend = self._backend(scn, self._clock)
        ticks = []
        try:
            backend.enable_amplifiers()  # first: the axis is held when the brake lets go
            backend.release_brake()
            side = MachineSide(backend, self._limits(scn, box_m), rate, scn.t0_ns,
                               n, scn.safety.lockstep_timeout_s)
            loop = ClosedLoop(scn, side=side)
            every = max(1, n // 20)
            while not loop.done:
                if progress is not None and loop.k % every == 0:
                    progress(loop.k, n)
                tick = loop.step()
                ticks.append(tick)
                if tick.faults:  # the experiment ends at its first fault
                    break
        finally:
            backend.close()
        if progress is not None:
            progress(n, n)
        started_s = self.elapsed_s
        self._clock += len(ticks)
        run = TickLog.of_ticks(scn, ticks, 0).to_run_data()
        metrics = run_metrics(run, scn.path)
        metrics.update({"scenario": name, "mode": "offline",
                        "rate_hz": rate, "duration_s": len(ticks) / rate,
                        "controller": scn.controller.kind, "box_mm": (
                            None if box_m is None else box_m * 1e3)})
        if bag is not None:
            write_run_bag(bag, run, scn.t0_ns)
            (bag / "summary.json").write_text(json.dumps(finite_or_none(metrics), indent=2)
                                              + "\n")
        return Record(name, rate, run.effort.copy(), run.measured.copy(),
                      run.setpoint.copy(), bag, list(metrics["faults"]), metrics, started_s)


def return_text(name: str, here_m: Vec3, start_m: Vec3, gains_v_per_m: Mapping[str, float],
                settle_s: float, rate_hz: float, following_error_m: float | None) -> str:
    """The scenario of a return to the start: a line from `here_m` to `start_m` (m) at
    RETURN_FEED_MM_S under P laws (V/m per axis), then `settle_s` of holding there."""
    here, start = np.asarray(here_m, float), np.asarray(start_m, float)
    dist_mm = float(np.linalg.norm(here - start)) * 1e3
    if dist_mm * 1e-3 <= RETURN_TOLERANCE_M:
        path: dict[str, Any] = {"type": "hold", "position_mm": [float(v) * 1e3 for v in start]}
        move_s = 0.0
    else:
        path = {"type": "line", "start_mm": [float(v) * 1e3 for v in here],
                "end_mm": [float(v) * 1e3 for v in start]}
        move_s = dist_mm / RETURN_FEED_MM_S + 2 * RETURN_FEED_MM_S / RETURN_ACCEL_MM_S2
    doc: dict[str, Any] = {
        "description": f"{name}: back to the start and settle there", "rate_hz": rate_hz,
        "seed": 0, "path": path,
        "limits": {"feed_mm_s": RETURN_FEED_MM_S, "acceleration_mm_s2": RETURN_ACCEL_MM_S2,
                   "jerk_mm_s3": RETURN_JERK_MM_S3},
        "duration_s": round(move_s + settle_s, 3),
        "controller": p_law(gains_v_per_m)}
    if following_error_m:
        doc["safety"] = {"following_error_mm": following_error_m * 1e3}
    return yaml.safe_dump(doc, sort_keys=False, width=10_000)


class SimulatedMachine(BackendMachine):
    """A machine-model file plus a disturbance list (scenario `disturbance:` syntax, YAML
    text or terms), simulated exactly as the offline loop simulates a scenario's plant (a
    `SimBackend`), its disturbance on the machine's clock."""

    def __init__(self, model: str | Path | MachineModel,
                 disturbance: str | list[Term] | None = None,
                 seed: int = 0, delay_ticks: int = 0, rate_hz: float = 1000.0) -> None:
        loaded = model if isinstance(model, MachineModel) else load_machine_model(model)
        self._terms: list[Term] = (parse_disturbance_text(disturbance)
                                   if isinstance(disturbance, str) else list(disturbance or []))
        self._seed = int(seed)
        self._delay = int(delay_ticks)
        super().__init__(loaded, self._simulator, rate_hz, keeps_state=False)

    def _simulator(self, scn: Any, start_tick: int) -> Backend:
        """The simulator of the machine for one experiment, from rest, opened."""
        from mill_plant.backends import SimBackend
        from mill_plant.sim import MachineSim

        table = _ClockTable(self._terms, scn.rate_hz, scn.n_ticks, self._seed, start_tick)
        backend = SimBackend(MachineSim(self._model, scn.rate_hz, table, self._delay, None))
        backend.open()
        return backend
