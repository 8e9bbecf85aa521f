"""What a report page needs from a bag's stored scenario: rate, amplifier limits, the path,
the part program, the disturbance tones, a line on the controller. A bag without a usable
scenario text gets the fall-backs (rate from the stamps, no limits, no tones, the setpoints
as the path)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from mill_bag.bagio import RunData
from mill_common.contract import AXES
from mill_sim.plots.signal import alias_hz, sample_rate_hz

__all__ = ["Tone", "ScenarioInfo", "scenario_info"]


@dataclass(frozen=True)
class Tone:
    """A frequency a disturbance of the scenario puts into the errors, as sampled."""

    hz: float  # where it appears in the spectrum of the sampled errors
    label: str  # "disturbance 11.94 Hz (75 rad/s), x y z"


@dataclass
class ScenarioInfo:
    rate_hz: float
    limits_v: dict[str, float] = field(default_factory=dict)  # command limit per axis [V]
    machine: str = ""
    curve: Any = None  # the geometric path (mill_trajectory Curve) or None
    program: Any = None  # the part program (gcode.Program) or None
    tones: list[Tone] = field(default_factory=list)
    noise_band_hz: float | None = None  # the widest measurement-noise band
    controller: str = ""
    disturbance: str = "none"
    problems: list[str] = field(default_factory=list)  # what could not be read


def _controller_line(raw: Any) -> str:
    if not isinstance(raw, dict):
        return "?"
    parts = [str(raw.get("type", "?"))]
    if raw.get("file"):
        parts.append(str(raw["file"]))
    if raw.get("feedforward"):
        parts.append("+ model-inverse feedforward")
    im = raw.get("internal_model")
    if isinstance(im, dict):
        w = im.get("frequency_rad_s")
        ws = w if isinstance(w, list) else [w]
        parts.append("+ internal model" + (f" {', '.join(f'{v:g}' for v in ws)} rad/s"
                                           if w is not None else " (adaptive)"))
    if raw.get("contour"):
        c = raw["contour"]
        parts.append("+ cross-coupling" + (f" ({c['type']})" if isinstance(c, dict)
                                           and "type" in c else ""))
    return " ".join(parts)


def scenario_info(run: RunData) -> ScenarioInfo:
    """The page's facts of a run's stored scenario (fall-backs where it has none)."""
    from mill_common.config import parse_yaml
    from mill_common.machine import load_machine_model
    from mill_plant.cutting import Cutting
    from mill_plant.disturbance import Noise, Sinusoid, parse_disturbances
    from mill_trajectory.planning import program_spindle_rpm, read_path

    info = ScenarioInfo(rate_hz=sample_rate_hz(run.stamps_ns))
    if not run.scenario_text:
        info.problems.append("no /mill/scenario in the bag")
        return info
    try:
        top = parse_yaml(run.scenario_text, "scenario")
        info.rate_hz = top.number("rate_hz")
        info.controller = _controller_line(top.raw("controller", None))
        planned = read_path(top, None)
        info.curve, info.program = planned.curve, planned.program
        terms = parse_disturbances(top.sections("disturbance", []))
    except (ValueError, OSError) as exc:  # ConfigError is a ValueError
        info.problems.append(f"scenario: {exc}")
        return info
    info.machine = str(top.raw("machine", "machine_default"))
    try:
        machine = load_machine_model(info.machine)
        info.limits_v = {a: machine.axes[a].command_limit_v for a in AXES}
    except (ValueError, OSError) as exc:
        info.problems.append(f"machine model: {exc}")
    rate = info.rate_hz
    words = []
    for term in terms:
        axes = " ".join(term.axes)
        if isinstance(term, Sinusoid):
            hz = term.frequency_rad_s / (2 * math.pi)
            label = f"disturbance {hz:.2f} Hz ({term.frequency_rad_s:g} rad/s), {axes}"
            info.tones.append(Tone(alias_hz(hz, rate), label))
            words.append(f"sinusoid {term.amplitude_m * 1e6:g} um at "
                         f"{term.frequency_rad_s:g} rad/s ({hz:.2f} Hz) on {axes}")
        elif isinstance(term, Cutting):
            rpm = term.spindle_rpm if term.spindle_rpm is not None else \
                program_spindle_rpm(info.program)
            words.append(f"cutting load, {term.flutes} flutes at {abs(rpm):g} rpm")
            f = term.tooth_rate_hz(rpm)
            if f > 0:
                seen = alias_hz(f, rate)
                where = f", aliased to {seen:.1f} Hz" if abs(seen - f) > 1e-9 else ""
                info.tones.append(Tone(seen, f"tooth passing {f:.1f} Hz{where}"))
        elif isinstance(term, Noise):
            words.append(f"noise {term.rms_m * 1e6:g} um RMS to {term.bandwidth_hz:g} Hz "
                         f"on {axes}")
            info.noise_band_hz = max(info.noise_band_hz or 0.0, term.bandwidth_hz)
        else:
            words.append(type(term).__name__.lower() + f" on {axes}")
    info.disturbance = "; ".join(words) if words else "none"
    return info
