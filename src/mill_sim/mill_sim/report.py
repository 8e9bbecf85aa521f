"""`millctl report`: error figures of bags, a table beside the source's, and the report
pages (PNG and SVG; drawn by `mill_sim.plots`, imported only when a page is drawn)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from mill_bag.bagio import RunData, read_run
from mill_common.console import emit_json, finite_or_none, root_pairs
from mill_sim.metrics import SOURCE_RMS_UM, run_metrics
from mill_sim.part_table import format_parts, part_of_run
from mill_sim.scenario import path_of_scenario_text, scenario_name_of_text

__all__ = ["metrics_of_bag", "format_table", "plot_run", "plot_compare", "plot_name", "emit",
           "finite_or_none", "root_pairs"]


def metrics_of_run(run: RunData) -> dict[str, Any]:
    name = scenario_name_of_text(run.scenario_text, run.name)
    path = path_of_scenario_text(run.scenario_text) if run.scenario_text else None
    m = run_metrics(run, path)
    m["scenario"] = name
    part = part_of_run(run, run.scenario_text) if run.scenario_text else None
    if part is not None:
        m["part"] = part
    return m


def metrics_of_bag(bagdir: Path) -> tuple[RunData, dict[str, Any]]:
    run = read_run(bagdir)
    m = metrics_of_run(run)
    m["bag"] = str(bagdir)
    return run, m


def _f(v: float, width: int = 8) -> str:
    return f"{v:{width}.2f}" if math.isfinite(v) else f"{'-':>{width}}"


def _fault_mark(result: dict[str, Any]) -> str:
    """`  FAULT: WATCHDOG y, ...` after the row of a run that ended by a fault."""
    from mill_sim.faults import fault_codes

    codes = fault_codes(result)
    return f"  FAULT: {', '.join(codes)}" if codes else ""


def _e(v: float, width: int = 8) -> str:
    """An error figure: two decimals, four below 1 um (the feedforward rows reach nm)."""
    return f"{v:{width}.4f}" if math.isfinite(v) and 0 < abs(v) < 0.995 else _f(v, width)


def _ms(v: Any) -> str:
    return f"{v * 1e3:.3f} ms" if isinstance(v, (int, float)) and math.isfinite(v) else "-"


def realtime_line(result: dict[str, Any]) -> str | None:
    """The timing of a real-time run under its row (None for lockstep): deadline misses
    (the worst axis) of the ticks, command latency p50/p99, the worst gap between two
    ticks' commands, the DAQ exchange's round trip p50/p99/max, the scheduling."""
    plant = result.get("plant") or {}
    ticks = plant.get("ticks")
    if not result.get("realtime") or not ticks:
        return None
    misses = max((plant.get("deadline_misses") or {}).values(), default=0)
    parts = [f"deadline misses {misses} of {ticks} ticks ({100.0 * misses / ticks:.2f}%)",
             f"latency p50 {_ms(plant.get('latency_p50_s'))}, "
             f"p99 {_ms(plant.get('latency_p99_s'))}"]
    if plant.get("worst_gap_s") is not None:
        parts.append(f"worst gap {_ms(plant['worst_gap_s'])}")
    link = plant.get("link") or {}
    if link:
        parts.append(f"DAQ exchange p50 {_ms(link.get('exchange_p50_s'))}, "
                     f"p99 {_ms(link.get('exchange_p99_s'))}, "
                     f"max {_ms(link.get('exchange_max_s'))}")
    if plant.get("scheduler"):
        parts.append(str(plant["scheduler"]))
    return f"{'':<33} {'rt':<7} " + "; ".join(parts)


def format_table(results: list[dict[str, Any]]) -> str:
    """RMS errors (um) per run, with the source's figures beside the thesis scenarios."""
    head = (f"{'scenario':<33} {'':<7} {'Ex':>8} {'Ey':>8} {'Ez':>8} {'Ec':>8} "
            f"{'meas Ec':>8} {'true Ec':>8} {'sat x%':>7} {'sat y%':>7} {'sat z%':>7}")
    lines = ["RMS errors in um (Ec: tangent-line contour error; meas Ec: distance of the measured "
             "position to the path; true Ec: of the true position)", head, "-" * len(head)]
    for r in results:
        rms, sat = r["rms_um"], r["saturation_percent"]
        label = "beyond" if r.get("beyond_source") else "ours"
        lines.append(
            f"{r['scenario']:<33} {label:<7} {_e(rms['x'])} {_e(rms['y'])} {_e(rms['z'])} "
            f"{_e(rms['contour'])} {_e(rms.get('measured_contour', math.nan))} "
            f"{_e(rms['true_contour'])} {_f(sat['x'], 7)} {_f(sat['y'], 7)} {_f(sat['z'], 7)}"
            + _fault_mark(r))
        timing = realtime_line(r)
        if timing:
            lines.append(timing)
        src = SOURCE_RMS_UM.get(r["scenario"])
        if src:
            lines.append(f"{'':<33} {'source':<7} " + " ".join(_f(v) for v in src))
    parts = format_parts(results)
    return "\n".join(lines) + ("\n" + parts if parts else "")


def plot_name(scenario: str) -> str:
    """The PNG's file name of a scenario's plot (a name a bag carries, made a plain file
    name: no directory separators)."""
    stem = scenario.replace("/", "_").replace("\0", "_")
    return f"{stem if stem not in ('', '.', '..') else 'run'}.png"


def plot_run(run: RunData, metrics: dict[str, Any], out_png: Path) -> Path:
    """The run's report page (`mill_sim.plots.page`) as out_png and, beside it, the same
    page as SVG; returns out_png."""
    from mill_sim.plots.page import write_page

    return write_page(run, metrics, out_png)[0]


def plot_compare(runs: list[tuple[RunData, dict[str, Any]]], out_png: Path) -> list[Path]:
    """The comparison page of several runs (`mill_sim.plots.compare`) as out_png and SVG."""
    from mill_sim.plots.compare import write_compare

    return write_compare(runs, out_png)


def emit(results: dict[str, Any] | list[dict[str, Any]], as_json: bool) -> None:
    """Run results on stdout: the JSON document alone, or the table beside the source's."""
    if as_json:
        emit_json(results)
    else:
        print(format_table(results if isinstance(results, list) else [results]))
