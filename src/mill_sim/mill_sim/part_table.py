"""The part section of reports and the `millctl cuts` table beside the source's chapter 4."""

from __future__ import annotations

import math
from typing import Any

from mill_bag.bagio import RunData
from mill_common.config import parse_yaml
from mill_sim.part_metrics import part_metrics

__all__ = ["CUT_SCENARIOS", "SOURCE_CUTS", "part_of_run", "format_parts", "format_cuts"]

CUT_SCENARIOS = ("cut_circle_ccpid", "cut_circle_hinf", "cut_square_ccpid", "cut_square_hinf")
# The source's microscope measurements (chapter 4): size error [%], size [um] where given,
# and what it saw.
SOURCE_CUTS: dict[str, tuple[float, str, str]] = {
    "cut_circle_ccpid": (0.4, "diameter 5021", "oscillation, an artefact"),
    "cut_circle_hinf": (2.38, "radius error", "no oscillation"),
    "cut_square_ccpid": (1.16, "sides 5047, 5058", "oscillations, artefacts"),
    "cut_square_hinf": (0.07, "-", "no oscillation"),
}


def part_of_run(run: RunData, scenario_text: str) -> dict[str, Any] | None:
    """The `part` section of a run whose stored scenario carries a program (else None)."""
    from mill_sim.scenario import program_of_scenario_text

    program = program_of_scenario_text(scenario_text)
    if program is None:
        return None
    top = parse_yaml(scenario_text, "scenario")
    return part_metrics(run, program, top.number("rate_hz"),
                        top.optional_quantity("tool_diameter", "length"))


def _f(v: Any, width: int = 9, digits: int = 2) -> str:
    ok = isinstance(v, (int, float)) and math.isfinite(v)
    return f"{v:{width}.{digits}f}" if ok else f"{'-':>{width}}"


def _size(p: dict[str, Any]) -> tuple[float, float]:
    """(size [um], error [%]): the diameter of a circle, the worst side of a square."""
    if p["kind"] == "circle":
        return p["diameter_um"], p["diameter_error_percent"]
    if p["kind"] == "square":
        worst = max(p["side_lengths_um"], key=lambda x: abs(x - p["programmed_side_um"]))
        return worst, p["side_error_percent"]
    return math.nan, math.nan


def format_parts(results: list[dict[str, Any]]) -> str:
    """The part section: size and its error, roundness or corner error, oscillation."""
    rows = [r for r in results if r.get("part")]
    if not rows:
        return ""
    head = (f"{'scenario':<24} {'kind':<7} {'size um':>9} {'error %':>9} {'round um':>9} "
            f"{'corner um':>9} {'osc Hz':>9} {'osc um':>9}")
    lines = ["", "Part (circle: fitted diameter; square: the side furthest from its programmed "
             "length; the tool's true position)", head, "-" * len(head)]
    for r in rows:
        p = r["part"]
        size, err = _size(p)
        lines.append(f"{r['scenario']:<24} {p['kind']:<7} {_f(size)} {_f(err, digits=3)} "
                     f"{_f(p.get('roundness_um'))} {_f(p.get('corner_error_um'))} "
                     f"{_f(p.get('oscillation_hz'))} {_f(p.get('oscillation_um'), digits=4)}")
        if p.get("inner_edge_diameter_um") is not None:  # a tool diameter was given
            lines.append(f"{'':<24} groove edges: inner {p['inner_edge_diameter_um']:.2f} um, "
                         f"outer {p['outer_edge_diameter_um']:.2f} um")
    return "\n".join(lines)


def format_cuts(results: list[dict[str, Any]]) -> str:
    """The four cuts beside the source's chapter 4 measurements."""
    head = (f"{'cut':<18} {'size um':>9} {'error %':>9} {'source %':>9} {'source':<18} "
            f"{'osc Hz':>8} {'osc um':>8}  source saw")
    lines = ["Chapter 4 cuts (size error: circle diameter, square worst side; the source "
             "measured real parts)", head, "-" * len(head)]
    for r in results:
        p = r["part"]
        size, err = _size(p)
        src_err, src_size, src_saw = SOURCE_CUTS.get(r["scenario"], (math.nan, "", ""))
        lines.append(f"{r['scenario']:<18} {_f(size)} {_f(err, digits=3)} {_f(src_err)} "
                     f"{src_size:<18} {_f(p['oscillation_hz'], 8)} "
                     f"{_f(p['oscillation_um'], 8, 4)}  {src_saw}")
    return "\n".join(lines)
