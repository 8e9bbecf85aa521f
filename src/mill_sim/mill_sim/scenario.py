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
import yaml

from mill_common.config import ConfigError, load_yaml, parse_yaml
from mill_common.config import _Loader as YamlLoader
from mill_common.console import shown
from mill_common.contract import AXES, SCENARIO_NAME_PREFIX, period_ns, scenario_name_of_text
from mill_common.machine import MachineModel, load_machine_model
from mill_common.resources import share_roots, shipped_file
from mill_common.timing import scenario_timing
from mill_control.gate import GateThresholds, parse_gate_thresholds
from mill_control.specs import ControllerSpec, ExcitationSpec, parse_controller
from mill_plant.cutting import Cutting, InputLoad, input_load
from mill_plant.disturbance import (
    CHUNK_TICKS,
    DisturbanceTable,
    Term,
    check_rate,
    parse_disturbances,
)
from mill_plant.node_params import PLANT
from mill_plant.safety_config import SafetyConfig, parse_safety
from mill_sim.budget import (
    DEFAULT_MAX_TICKS,
    check_memory,
    check_ticks,
    run_memory_bytes,
)
from mill_trajectory.gcode import Program
from mill_trajectory.paths import Curve, Line
from mill_trajectory.planning import (
    PathLimits,
    Trajectory,
    plan,
    program_block,
    program_spindle_rpm,
    read_path,
    scenario_limits,
    setpoint_arrays,
)
from mill_trajectory.sampler import check_travel, sample_path
from mill_trajectory.scurve import ScurveLimits, plan_scurve
from mill_trajectory.streaming import ProgramTrajectory

__all__ = ["Scenario", "load_scenario", "parse_scenario", "scenario_path", "shipped_scenarios",
           "path_of_scenario_text", "program_of_scenario_text", "scenario_name_of_text",
           "stored_text", "load_program", "section_text"]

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
    path: Curve
    path_spec: dict[str, Any]  # SI path spec (for rebuilding the path from a bag)
    limits: ScurveLimits
    controller: ControllerSpec
    disturbances: list[Term]
    trajectory: Trajectory
    gate: GateThresholds
    settle_ticks: int  # ticks at rest appended to the motion
    safety: SafetyConfig
    path_limits: PathLimits | None = None  # limits incl. the rapid feed (G-code programs)
    program: Program | None = None  # the part program of a `path: {type: gcode}` scenario
    warnings: tuple[str, ...] = ()  # the planner's (feeds clipped to the limit)
    tool_diameter_m: float | None = None  # for the groove edges of the part metrics

    @property
    def cross_coupled(self) -> bool:
        return self.controller.cross_coupled

    def disturbance_table(self, chunk_ticks: int = CHUNK_TICKS) -> DisturbanceTable:
        """The output disturbance of the run's ticks (m; evaluated `chunk_ticks` at a time)."""
        return DisturbanceTable(self.disturbances, self.rate_hz, self.n_ticks, self.seed,
                                chunk_ticks)

    def input_load(self) -> InputLoad | None:
        """The cutting load [V] at the plant input per tick (None without `type: cutting`)."""
        if not any(isinstance(t, Cutting) for t in self.disturbances):
            return None
        pos, vel = setpoint_arrays(self.trajectory, self.n_ticks)
        return input_load(self.disturbances, self.rate_hz, pos, vel,
                          program_spindle_rpm(self.program))


def scenario_path(name: str) -> Path:
    """A shipped scenario name or a YAML file path. The shipped scenarios are mill_bringup's
    data, found through the ament index where mill_bringup is installed (mill_sim declares no
    dependency on it: mill_bringup depends on this package)."""
    return shipped_file("mill_bringup", "scenarios", name, "scenario")


def shipped_scenarios() -> list[str]:
    """The names of the scenarios mill_bringup ships (its share directory, found as
    `scenario_path` finds them)."""
    return sorted({p.stem for root in share_roots("mill_bringup", "scenarios") if root.is_dir()
                   for p in root.glob("*.yaml")})


def path_of_scenario_text(text: str) -> Curve:
    """The geometric path of a scenario's YAML text (as stored in a bag: G-code included)."""
    return read_path(parse_yaml(text, "scenario"), None).curve


def program_of_scenario_text(text: str) -> Program | None:
    """The part program a stored scenario carries (None if its path is not G-code)."""
    return read_path(parse_yaml(text, "scenario"), None).program


def stored_text(scn: Scenario) -> str:
    """The scenario text as stored in bags: its name on a comment line, then the YAML (with
    the part program under `program:` when the path is G-code: a bag is complete)."""
    return f"{SCENARIO_NAME_PREFIX}{scn.name}\n{scn.text}"


def section_text(scn: Scenario, key: str, default: Any) -> str:
    """A top-level section of the scenario as written, as one line of YAML (flow style,
    exact float reprs; read with the loader's own YAML rules): what a node receives."""
    raw = (yaml.load(scn.text, Loader=YamlLoader) or {}).get(key, default)
    return yaml.safe_dump(raw, default_flow_style=True, width=10_000).strip()


def load_scenario(name_or_path: str, max_ticks: int = DEFAULT_MAX_TICKS,
                  feed_override_percent: float | None = None,
                  allow_long_dwell: bool = False) -> Scenario:
    """Load, validate and plan a scenario (shipped name or YAML path); a feed override [%]
    and `allow_long_dwell` (G-code paths only) go into the scenario text, so the nodes and
    the bag see them."""
    p = scenario_path(name_or_path)
    name = _run_name(p)
    _, text = load_yaml(p, "scenario")
    keys = _program_keys(feed_override_percent, allow_long_dwell)
    if keys:
        text = _with_path_keys(text, name, keys)
    return parse_scenario(text, name, max_ticks, p.resolve().parent)


def _run_name(p: Path) -> str:
    """A scenario's name, its file's stem: it names the run, its bag and its log lines, so
    it must be printable (ConfigError for a newline or another control character)."""
    if not p.stem.isprintable():
        raise ConfigError(f"{shown(p)}: the file's name names the run, its bag and its log "
                          "lines, and holds a control character: rename the file")
    return p.stem


def load_program(program: str, feed_override_percent: float | None = None,
                 max_ticks: int = DEFAULT_MAX_TICKS, allow_long_dwell: bool = False
                 ) -> Scenario:
    """A part program run with the shipped `program_default` scenario (named after the
    program's file); the program file must exist."""
    prog = Path(program)
    if not prog.exists() or prog.is_dir():  # a FIFO or a device: the reader refuses it
        raise ConfigError(f"program not found: {shown(program)}")
    _run_name(prog)
    p = scenario_path("program_default")
    _, text = load_yaml(p, "scenario")
    keys = {"file": str(prog.resolve()), **_program_keys(feed_override_percent,
                                                          allow_long_dwell)}
    return parse_scenario(_with_path_keys(text, prog.stem, keys), prog.stem, max_ticks,
                          p.parent)


def _program_keys(feed_override_percent: float | None, allow_long_dwell: bool
                  ) -> dict[str, Any]:
    """The `path:` keys of the run options (only those given)."""
    keys: dict[str, Any] = {}
    if feed_override_percent is not None:
        keys["feed_override_percent"] = feed_override_percent
    if allow_long_dwell:
        keys["allow_long_dwell"] = True
    return keys


def _with_path_keys(text: str, name: str, keys: dict[str, Any]) -> str:
    """The scenario text with keys of its `path:` replaced (re-dumped: comments are lost)."""
    doc = yaml.load(text, Loader=YamlLoader) or {}  # the strict loader's number syntax
    path = doc.get("path")
    if not isinstance(path, dict) or path.get("type") != "gcode":
        what = ("a feed override" if "feed_override_percent" in keys
                else "allowing long dwells")
        raise ConfigError(f"{name}.path: {what} needs `type: gcode`")
    path.update(keys)
    return yaml.safe_dump(doc, sort_keys=False, width=10_000)


def _motion_ticks(path: Curve, limits: ScurveLimits, rate: float, settle_ticks: int) -> int:
    """The tick count `sample_path` gives, from the S-curve durations alone (no tables)."""
    try:
        durations = [plan_scurve(seg.length, limits).duration for seg in path.segments()]
    except OverflowError:  # limits so small that the motion time overflows a float
        return math.inf  # type: ignore[return-value]
    motion_s = float(np.cumsum([0.0, *durations])[-1])
    n = motion_s * rate + 1 + settle_ticks
    return math.ceil(motion_s * rate) + 1 + settle_ticks if n < 2**62 else n  # type: ignore[return-value]


def _check_geometry(path: Curve, machine: MachineModel, where: str) -> None:
    """The travel limits on the path's geometry (a line's ends, 4097 points of any other
    segment), before any table is sampled: a path far outside is refused at once."""
    lo = np.array([machine.axes[a].travel_min_m for a in AXES])
    hi = np.array([machine.axes[a].travel_max_m for a in AXES])
    for seg in path.segments():
        n = 2 if isinstance(seg, Line) else 4097
        p, _, _ = seg.evaluate(np.linspace(0.0, seg.length, n))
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


def parse_scenario(text: str, name: str, max_ticks: int = DEFAULT_MAX_TICKS,
                   base_dir: Path | None = None, machine: MachineModel | None = None
                   ) -> Scenario:
    """Validate and plan a scenario text; G-code files are relative to `base_dir`.
    `machine`: the model to use when the text names none (instead of the default file)."""
    top = parse_yaml(text, name)
    top.string("description", "")
    rate, t0_ns = scenario_timing(top, name)
    lo, hi = PLANT.by_name["seed"].int_range()  # the range the plant node accepts
    seed = top.integer("seed", 0, min=lo, max=hi)
    delay = top.integer("delay_ticks", 0, min=0)
    if delay > 1:
        raise ConfigError(f"{name}.delay_ticks: must be 0 or 1, got {delay}")
    if machine is None or top.has("machine"):
        machine = load_machine_model(top.string("machine", "machine_default"))

    planned = read_path(top, base_dir)
    path, path_spec = planned.curve, planned.spec
    path_limits = scenario_limits(top, planned)
    limits = path_limits.scurve()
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
    lower = [machine.axes[a].travel_min_m for a in AXES]
    upper = [machine.axes[a].travel_max_m for a in AXES]
    if planned.program is None:
        _check_geometry(path, machine, name)
        motion_ticks = _motion_ticks(path, limits, rate, settle_ticks)
    else:  # a program plans in proportion to its length and samples lazily
        try:  # its messages name the program's file and line
            program_traj = plan(planned, path_limits, rate, settle_ticks, None, None)
            assert isinstance(program_traj, ProgramTrajectory)
            if program_traj.n_ticks <= max_ticks:  # counted before the travel check
                program_traj.check_travel(lower, upper)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
        motion_ticks = program_traj.n_ticks
    check_ticks(motion_ticks, max_ticks, f"{name}: the path at these limits")
    if duration is not None and duration * rate > max_ticks:
        check_ticks(duration * rate, max_ticks, f"{name}.duration")
    n_ticks = motion_ticks if duration is None else round(duration * rate)
    if isinstance(controller, ExcitationSpec) and duration is None:
        n_ticks = max(n_ticks, controller.n_ticks)  # the whole experiment
    check_ticks(n_ticks, max_ticks, f"{name}.duration" if duration is not None else name)
    _check_stamps(t0_ns, n_ticks, period_ns(rate), name)
    if planned.program is None:
        check_memory(run_memory_bytes(0, motion_ticks, "offline"),
                     f"{name}: sampling the path at these limits")
        sampled = sample_path(path, limits, rate, extra_ticks=settle_ticks)
        try:
            check_travel(sampled, lower, upper)
        except ValueError as exc:
            raise ConfigError(f"{name}: {exc}") from None
        traj: Trajectory = sampled
    else:
        traj = program_traj
    if duration is None:
        n_ticks = max(n_ticks, traj.n_ticks)
    tool = top.optional_quantity("tool_diameter", "length", positive=True)
    gate = parse_gate_thresholds(top.section("gate", {}))
    safety = parse_safety(top.section("safety", {}))
    top.finish()
    if planned.program is not None and not top.has("program"):
        text = text.rstrip("\n") + "\n" + program_block(planned)  # the bag carries it
    warnings = tuple(getattr(traj, "warnings", ()))
    return Scenario(name, text, rate, t0_ns, seed, delay, n_ticks, machine, path, path_spec,
                    limits, controller, disturbances, traj, gate, settle_ticks, safety,
                    path_limits, planned.program, warnings, tool)
