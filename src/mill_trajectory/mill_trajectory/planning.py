"""From a scenario's `path:` and `limits:` to a trajectory: the one entry point that the
scenario loader, the trajectory node (`scenario_trajectory` of the stored scenario text)
and the plant node (cutting load) share.

`path: {type: gcode, file: PART.ngc, origin_mm: [x, y, z]}` names a part program (file
relative to the scenario file; optional `allow_long_dwell`, `refuse_pauses`: the reader's
`GcodeOptions`); its text travels with the scenario as the top-level key
`program: {file: NAME, text: ...}` (what bags store), so a stored scenario is complete.
Other path types are the primitives of `paths`, sampled by `sampler`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path as FsPath
from typing import Any

import numpy as np
import yaml

from mill_common.config import ConfigError, Section, parse_yaml
from mill_common.contract import AXES
from mill_common.machine import load_machine_model

from .gcode import GcodeError, GcodeOptions, Program, parse_program
from .paths import Curve, Hold, path_from_spec
from .pieces import MotionLimits
from .program_path import ProgramPath
from .sampler import SampledTrajectory, check_travel, sample_path
from .scurve import ScurveLimits
from .spec import path_spec_from_section
from .streaming import ProgramTrajectory, plan_program

__all__ = ["PathLimits", "PlannedPath", "read_path", "read_limits", "plan", "program_block",
           "Trajectory", "spec_from_section", "plan_from_spec", "setpoint_arrays",
           "program_spindle_rpm", "trajectory_of_scenario_text", "scenario_limits",
           "scenario_trajectory"]

Trajectory = SampledTrajectory | ProgramTrajectory
MAX_PROGRAM_BYTES = 64 * 2**20  # a part program larger than this is refused


@dataclass(frozen=True)
class PathLimits:
    """Limits along the path [m/s, m/s^2, m/s^3]; ``rapid`` [m/s]: G0 speed (programs)."""

    feed: float
    acceleration: float
    jerk: float
    rapid: float

    def scurve(self) -> ScurveLimits:
        return ScurveLimits(self.feed, self.acceleration, self.jerk)

    def motion(self, feed_scale: float = 1.0) -> MotionLimits:
        return MotionLimits(self.feed, self.rapid, self.acceleration, self.jerk,
                            feed_scale=feed_scale)


@dataclass(frozen=True)
class PlannedPath:
    """A scenario's path: the SI spec (for nodes and bags), the curve (distances), and the
    program when it is G-code."""

    spec: dict[str, Any]
    curve: Curve
    program: Program | None = None


def read_limits(sec: Section) -> PathLimits:
    """`limits: {feed_*, acceleration_*, jerk_*, rapid_* (optional, default the feed)}`."""
    feed = sec.quantity("feed", "velocity", positive=True)
    lim = PathLimits(feed, sec.quantity("acceleration", "acceleration", positive=True),
                     sec.quantity("jerk", "jerk", positive=True),
                     sec.quantity("rapid", "velocity", default=feed, positive=True))
    sec.finish()
    return lim


def _read_text(path: FsPath, name: str) -> str:
    try:
        size = path.stat().st_size
    except OSError:
        raise ConfigError(f"{name}: cannot read the program file {path}") from None
    if size > MAX_PROGRAM_BYTES:
        raise ConfigError(f"{name}: program larger than {MAX_PROGRAM_BYTES >> 20} MiB")
    data = path.read_bytes()
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[:exc.start].count(b"\n") + 1
        raise ConfigError(f"{name}:{line}: not a text file (not UTF-8)") from None
    if "\0" in text:
        raise ConfigError(f"{name}:{text[:text.index(chr(0))].count(chr(10)) + 1}: not a text "
                          "file (NUL bytes)")
    return text


def read_path(top: Section, base_dir: FsPath | None) -> PlannedPath:
    """The scenario's `path:` (and `program:` for G-code), validated."""
    sec = top.section("path")
    if sec.data.get("type") != "gcode":
        if top.has("program"):
            raise ConfigError(f"{top.where}.program: only with `path: {{type: gcode}}`")
        spec = path_spec_from_section(sec)
        return PlannedPath(spec, path_from_spec(spec))
    sec.string("type")
    file = sec.string("file")
    origin = sec.quantities("origin", "length", default=[0.0, 0.0, 0.0], length=3)
    override = sec.number("feed_override_percent", 100.0, positive=True)
    options = _gcode_options(sec)
    sec.finish()
    name = FsPath(file).name
    if top.has("program"):  # a stored scenario carries its program
        prog = top.section("program")
        name = prog.string("file", name)
        text = prog.string("text")
        prog.finish()
    else:
        path = FsPath(file)
        if not path.is_absolute():
            path = (base_dir or FsPath.cwd()) / path
        text = _read_text(path, name)
    try:
        program = parse_program(text, name, (origin[0], origin[1], origin[2]), options)
        curve = ProgramPath(program)
    except GcodeError as exc:
        raise ConfigError(str(exc)) from None
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    spec = {"type": "gcode", "file": name, "origin": list(origin), "program": text,
            "feed_override_percent": override, **_options_spec(options)}
    return PlannedPath(spec, curve, program)


def _gcode_options(sec: Section) -> GcodeOptions:
    """The reader's options from a `type: gcode` path section (both default false)."""
    return GcodeOptions(allow_long_dwell=sec.boolean("allow_long_dwell", False),
                        refuse_pauses=sec.boolean("refuse_pauses", False))


def _options_spec(options: GcodeOptions) -> dict[str, bool]:
    """The options set, for the SI spec (only those not at their default)."""
    return {k: True for k in ("allow_long_dwell", "refuse_pauses") if getattr(options, k)}


def program_block(planned: PlannedPath) -> str:
    """The `program:` key that makes a scenario text carry its program ("" if none)."""
    if planned.program is None:
        return ""
    doc = {"program": {"file": planned.spec["file"], "text": planned.spec["program"]}}
    return yaml.dump(doc, Dumper=_BlockDumper, default_flow_style=False, allow_unicode=True,
                     width=10_000, sort_keys=False)


class _BlockDumper(yaml.SafeDumper):
    """Multi-line strings as literal blocks (`|`), so a stored program reads as written."""


_BlockDumper.add_representer(str, lambda d, s: d.represent_scalar(
    "tag:yaml.org,2002:str", s, style="|" if "\n" in s else None))


def plan(planned: PlannedPath, limits: PathLimits, rate_hz: float, extra_ticks: int,
         lower: Any, upper: Any) -> Trajectory:
    """Plan and sample the path; ValueError if it leaves the travel limits [m]."""
    if planned.program is not None:
        scale = planned.spec.get("feed_override_percent", 100.0) / 100.0
        program = plan_program(planned.program, limits.motion(scale), rate_hz, extra_ticks)
        program.check_travel(lower, upper)
        return program
    sampled = sample_path(planned.curve, limits.scurve(), rate_hz, extra_ticks=extra_ticks)
    check_travel(sampled, lower, upper)
    return sampled


def spec_from_section(sec: Section) -> dict[str, Any]:
    """An SI path spec from the trajectory node's `path` parameter (scenario `path:` syntax;
    G-code: the program text inline under `program`, the origin under `origin_mm`)."""
    if sec.data.get("type") != "gcode":
        return path_spec_from_section(sec)
    spec = {"type": sec.string("type"), "file": sec.string("file", "program"),
            "origin": sec.quantities("origin", "length", default=[0.0, 0.0, 0.0], length=3),
            "program": sec.string("program"),
            "feed_override_percent": sec.number("feed_override_percent", 100.0, positive=True)}
    spec.update(_options_spec(_gcode_options(sec)))
    sec.finish()
    return spec


def plan_from_spec(spec: dict[str, Any], limits: PathLimits, rate_hz: float,
                   extra_ticks: int, lower: Any, upper: Any) -> Trajectory:
    """`plan` from an SI spec of the `path` parameter (G-code: text inline)."""
    if spec.get("type") == "gcode":
        origin = spec.get("origin", [0.0, 0.0, 0.0])
        options = GcodeOptions(allow_long_dwell=bool(spec.get("allow_long_dwell", False)),
                               refuse_pauses=bool(spec.get("refuse_pauses", False)))
        program = parse_program(spec["program"], spec.get("file", "program"),
                                (origin[0], origin[1], origin[2]), options)
        return plan(PlannedPath(spec, ProgramPath(program), program), limits, rate_hz,
                    extra_ticks, lower, upper)
    return plan(PlannedPath(spec, path_from_spec(spec)), limits, rate_hz, extra_ticks,
                lower, upper)


def setpoint_arrays(traj: Trajectory, n_ticks: int) -> tuple[np.ndarray, np.ndarray]:
    """Setpoint position [m] and velocity [m/s] of ticks 0..n_ticks-1, (n, 3) each (held at
    the end point beyond the motion)."""
    if isinstance(traj, ProgramTrajectory):
        pos, vel, *_ = traj.sample(np.arange(n_ticks))
        return pos, vel
    k = np.minimum(np.arange(n_ticks), traj.n_ticks - 1)
    return traj.position[k], np.where((np.arange(n_ticks) < traj.n_ticks)[:, None],
                                      traj.velocity[k], 0.0)


def program_spindle_rpm(program: Program | None) -> float:
    """The spindle speed [rpm] of the program's first feed move with the spindle on (signed:
    M3 > 0, M4 < 0), 0 if none."""
    if program is None:
        return 0.0
    for m in program.moves:
        if m.kind in ("line", "arc") and m.spindle_rpm:
            return m.spindle_rpm
    return 0.0


def scenario_limits(top: Section, planned: PlannedPath) -> PathLimits:
    """A scenario's `limits:`; a hold path may go without (nothing moves: any limits do)."""
    if isinstance(planned.curve, Hold) and not top.has("limits"):
        return PathLimits(1.0, 1.0, 1.0, 1.0)
    return read_limits(top.section("limits"))


def trajectory_of_scenario_text(text: str, rate_hz: float) -> tuple[Trajectory, Program | None]:
    """The trajectory of a stored scenario text (its path and limits; G-code inline), for a
    node that needs the setpoints ahead (the plant's cutting load)."""
    top = parse_yaml(text, "scenario")
    planned = read_path(top, None)
    limits = scenario_limits(top, planned)
    inf = [math.inf] * 3
    return plan(planned, limits, rate_hz, 0, [-x for x in inf], inf), planned.program


def scenario_trajectory(text: str, rate_hz: float) -> Trajectory:
    """The setpoints of a stored scenario text (G-code inline) as the scenario loader plans
    them: its path and limits, `settle` at rest appended, its machine's travel limits
    checked (ValueError or ConfigError)."""
    top = parse_yaml(text, "scenario")
    planned = read_path(top, None)
    limits = scenario_limits(top, planned)
    settle_ticks = round(top.quantity("settle", "time", default=0.0) * rate_hz)
    machine = load_machine_model(top.string("machine", "machine_default"))
    return plan(planned, limits, rate_hz, settle_ticks,
                [machine.axes[a].travel_min_m for a in AXES],
                [machine.axes[a].travel_max_m for a in AXES])
