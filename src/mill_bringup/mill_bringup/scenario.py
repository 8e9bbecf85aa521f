"""Scenario files: what to run (path, limits, controller, disturbance, timing).

A scenario is a shipped name (`thesis_hinf`, ...) or a YAML path, read only through the
strict loader: unknown or misspelt keys, wrong types, NaN, negative limits and paths that
leave the machine's soft travel limits are refused with one line naming the key.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mill_bringup.budget import DEFAULT_MAX_TICKS, MAX_RATE_HZ, check_ticks
from mill_common.config import ConfigError, Section, load_yaml, parse_yaml
from mill_common.contract import AXES, DEFAULT_T0_NS, period_ns
from mill_common.resources import shipped_file
from mill_control.gate import GateThresholds
from mill_control.specs import ControllerSpec, ExcitationSpec, parse_controller
from mill_plant.disturbance import DisturbanceTable, Term, check_rate, parse_disturbances
from mill_plant.model import MachineModel, load_machine_model
from mill_trajectory.paths import Hold, path_from_spec
from mill_trajectory.paths import Path as MillPath
from mill_trajectory.sampler import SampledTrajectory, check_travel, sample_path
from mill_trajectory.scurve import ScurveLimits, plan_scurve
from mill_trajectory.spec import path_spec_from_section

__all__ = ["Scenario", "load_scenario", "parse_scenario", "scenario_path", "shipped_scenarios",
           "path_of_scenario_text", "scenario_name_of_text", "stored_text"]

@dataclass(frozen=True)
class Scenario:
    name: str
    text: str  # the scenario YAML, stored in the bag
    rate_hz: float
    t0_ns: int
    seed: int
    delay_ticks: int
    n_ticks: int
    machine: MachineModel
    path: MillPath
    path_spec: dict[str, Any]  # SI path spec (for rebuilding the path from a bag)
    limits: ScurveLimits
    controller: ControllerSpec
    disturbances: list[Term]
    trajectory: SampledTrajectory
    gate: GateThresholds
    settle_ticks: int  # ticks at rest appended to the motion
    safety: SafetyConfig

    @property
    def cross_coupled(self) -> bool:
        return self.controller.cross_coupled

    def disturbance_table(self) -> DisturbanceTable:
        return DisturbanceTable(self.disturbances, self.rate_hz, self.n_ticks, self.seed)


def scenario_path(name: str) -> Path:
    """A shipped scenario name or a YAML file path."""
    return shipped_file("mill_bringup", "scenarios", name, "scenario")


def shipped_scenarios() -> list[str]:
    d = Path(__file__).resolve().parents[1] / "scenarios"
    return sorted(p.stem for p in d.glob("*.yaml"))


def path_of_scenario_text(text: str) -> MillPath:
    """The geometric path of a scenario's YAML text (as stored in a bag)."""
    return path_from_spec(path_spec_from_section(parse_yaml(text, "scenario").section("path")))


def scenario_name_of_text(text: str, default: str) -> str:
    """The name recorded in a stored scenario's first line (`# mill scenario: NAME`)."""
    first = text.split("\n", 1)[0]
    prefix = "# mill scenario: "
    return first[len(prefix):].strip() if first.startswith(prefix) else default


def stored_text(scn: Scenario) -> str:
    """The scenario text as stored in bags: its name on a comment line, then the YAML."""
    return f"# mill scenario: {scn.name}\n{scn.text}"


def load_scenario(name_or_path: str, max_ticks: int = DEFAULT_MAX_TICKS) -> Scenario:
    """Load, validate and plan a scenario (shipped name or YAML path)."""
    p = scenario_path(name_or_path)
    _, text = load_yaml(p, "scenario")
    return parse_scenario(text, p.stem, max_ticks)


def _motion_ticks(path: MillPath, limits: ScurveLimits, rate: float, settle_ticks: int) -> int:
    """The tick count `sample_path` gives, from the S-curve durations alone (no tables)."""
    try:
        durations = [plan_scurve(seg.length, limits).duration for seg in path.segments()]
    except OverflowError:  # limits so small that the motion time overflows a float
        return math.inf  # type: ignore[return-value]
    motion_s = float(np.cumsum([0.0, *durations])[-1])
    n = motion_s * rate + 1 + settle_ticks
    return math.ceil(motion_s * rate) + 1 + settle_ticks if n < 2**62 else n  # type: ignore[return-value]


def _check_geometry(path: MillPath, machine: MachineModel, where: str) -> None:
    """The travel limits on the path's geometry (4097 points per segment), before any table
    is sampled: a path far outside is refused at once."""
    lo = np.array([machine.axes[a].travel_min_m for a in AXES])
    hi = np.array([machine.axes[a].travel_max_m for a in AXES])
    for seg in path.segments():
        p, _, _ = seg.evaluate(np.linspace(0.0, seg.length, 4097))
        pmin, pmax = p.min(axis=0), p.max(axis=0)
        for i, a in enumerate(AXES):
            if pmin[i] < lo[i] or pmax[i] > hi[i]:
                far, bound = (pmin[i], lo[i]) if pmin[i] < lo[i] else (pmax[i], hi[i])
                raise ConfigError(f"{where}: path leaves the travel limits: {a} reaches "
                                  f"{far * 1e3:.3f} mm {'<' if far < bound else '>'} "
                                  f"{bound * 1e3:.3f} mm")


def _check_stamps(t0_ns: int, n_ticks: int, period_ns: int, where: str) -> None:
    """Every stamp must fit a builtin_interfaces/Time (int32 seconds)."""
    last_s = (t0_ns + (n_ticks - 1) * period_ns) / 1e9
    if last_s >= 2**31:
        raise ConfigError(f"{where}.t0_s: the last tick would be stamped {last_s:.3g} s, "
                          f"beyond the {2**31 - 1} s a ROS time holds")


def parse_scenario(text: str, name: str, max_ticks: int = DEFAULT_MAX_TICKS) -> Scenario:
    top = parse_yaml(text, name)
    top.string("description", "")
    rate = top.number("rate_hz", positive=True, max=MAX_RATE_HZ)
    t0_s = top.quantity("t0", "time", default=DEFAULT_T0_NS / 1e9)
    if not 0 < t0_s < 2**31:
        raise ConfigError(f"{name}.t0: must be > 0 and below {2**31} s, got {t0_s:g} s")
    t0_ns = round(t0_s * 1e9)
    if t0_ns <= 0:
        raise ConfigError(f"{name}.t0: must be > 0 (a zero stamp reads as no time yet)")
    seed = top.integer("seed", 0, min=0)
    delay = top.integer("delay_ticks", 0, min=0)
    if delay > 1:
        raise ConfigError(f"{name}.delay_ticks: must be 0 or 1, got {delay}")
    machine = load_machine_model(top.string("machine", "machine_default"))

    path_spec = path_spec_from_section(top.section("path"))
    path = path_from_spec(path_spec)
    if isinstance(path, Hold) and not top.has("limits"):
        limits = ScurveLimits(1.0, 1.0, 1.0)  # nothing moves: any limits do
    else:
        lim = top.section("limits")
        limits = ScurveLimits(lim.quantity("feed", "velocity", positive=True),
                              lim.quantity("acceleration", "acceleration", positive=True),
                              lim.quantity("jerk", "jerk", positive=True))
        lim.finish()
    controller = parse_controller(top.section("controller"), rate, machine)
    disturbances = parse_disturbances(top.sections("disturbance", []))
    check_rate(disturbances, rate)

    settle = top.quantity("settle", "time", default=0.0)
    duration = top.optional_quantity("duration", "time", positive=True)
    if settle < 0:
        raise ConfigError(f"{name}.settle: must be >= 0")
    if settle * rate >= max_ticks:
        check_ticks(settle * rate, max_ticks, f"{name}.settle")
    settle_ticks = round(settle * rate)
    _check_geometry(path, machine, name)
    motion_ticks = _motion_ticks(path, limits, rate, settle_ticks)
    check_ticks(motion_ticks, max_ticks, f"{name}: the path at these limits")
    if duration is not None and duration * rate > max_ticks:
        check_ticks(duration * rate, max_ticks, f"{name}.duration")
    n_ticks = motion_ticks if duration is None else round(duration * rate)
    if isinstance(controller, ExcitationSpec) and duration is None:
        n_ticks = max(n_ticks, controller.signal.n_ticks)  # the whole experiment
    check_ticks(n_ticks, max_ticks, f"{name}.duration" if duration is not None else name)
    _check_stamps(t0_ns, n_ticks, period_ns(rate), name)
    traj = sample_path(path, limits, rate, extra_ticks=settle_ticks)
    lower = [machine.axes[a].travel_min_m for a in AXES]
    upper = [machine.axes[a].travel_max_m for a in AXES]
    try:
        check_travel(traj, lower, upper)
    except ValueError as exc:
        raise ConfigError(f"{name}: {exc}") from None
    if duration is None:
        n_ticks = max(n_ticks, traj.n_ticks)
    gate = _gate_thresholds(top.section("gate", {}))
    safety = _safety(top.section("safety", {}))
    top.finish()
    return Scenario(name, text, rate, t0_ns, seed, delay, n_ticks, machine, path, path_spec,
                    limits, controller, disturbances, traj, gate, settle_ticks, safety)


@dataclass(frozen=True)
class SafetyConfig:
    """Trip limits of the machine side (graph runs; see mill_plant.safety)."""

    following_error_m: float = 0.0  # per axis; 0 = off
    watchdog_ticks: int = 20  # real time: consecutive missed command ticks that trip
    lockstep_timeout_s: float = 5.0  # lockstep: a command missing this long trips


def _safety(sec: Section) -> SafetyConfig:
    d = SafetyConfig()
    fe = sec.quantity("following_error", "length", default=0.0)
    if fe < 0:
        raise ConfigError(f"{sec.where}.following_error: must be >= 0 (0 = off)")
    cfg = SafetyConfig(fe, sec.integer("watchdog_ticks", d.watchdog_ticks, min=1),
                       sec.quantity("lockstep_timeout", "time", default=d.lockstep_timeout_s,
                                    positive=True))
    sec.finish()
    return cfg


def _gate_thresholds(sec: Section) -> GateThresholds:
    """Optional `gate:` overrides of the stability gate's thresholds."""
    d = GateThresholds()
    th = GateThresholds(
        max_pole_radius=sec.number("max_pole_radius", d.max_pole_radius, positive=True, max=1.0),
        min_gain_margin_db=sec.number("min_gain_margin_db", d.min_gain_margin_db, min=0.0),
        min_phase_margin_deg=sec.number("min_phase_margin_deg", d.min_phase_margin_deg, min=0.0),
    )
    sec.finish()
    return th
