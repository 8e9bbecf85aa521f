"""Several bags on one page: the RMS figures as a table, contour and tracking errors vs
time overlaid (envelopes), the contour-error spectra overlaid with every bag's tones."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from mill_common.contract import AXES
from mill_sim.plots.data import UM, PageData, page_data
from mill_sim.plots.draw import band, figure, save, spectrum_line, time_axis_label, tone_marks
from mill_sim.plots.info import Tone

__all__ = ["compare_figure", "write_compare", "TABLE_COLUMNS", "compare_labels"]

# (column heading, metrics key): RMS in um, then the saturated share in %
TABLE_COLUMNS = (("Ex", "x"), ("Ey", "y"), ("Ez", "z"), ("Ec tangent line", "contour"),
                 ("Ec encoder", "measured_contour"), ("Ec true", "true_contour"))
_ROW_IN = 0.3  # height of a table row [in]


def compare_labels(metrics: list[dict[str, Any]]) -> list[str]:
    """One label per bag: its scenario, with the bag's directory where scenarios repeat."""
    names = [str(m.get("scenario", "?")) for m in metrics]
    return [n if names.count(n) == 1 else f"{n} [{Path(str(m.get('bag', '?'))).name}]"
            for n, m in zip(names, metrics)]


def _f(v: Any, digits: int = 2) -> str:
    return f"{v:.{digits}f}" if isinstance(v, (int, float)) and math.isfinite(v) else "-"


def _table(ax: Any, pages: list[PageData], labels: list[str]) -> None:
    ax.set_label("table")
    ax.axis("off")
    head = ["bag"] + [h for h, _ in TABLE_COLUMNS] + [f"sat {a} %" for a in AXES]
    rows = []
    for d, label in zip(pages, labels):
        rms, sat = d.metrics["rms_um"], d.metrics["saturation_percent"]
        rows.append([label] + [_f(rms.get(k, math.nan)) for _, k in TABLE_COLUMNS]
                    + [_f(sat[a], 1) for a in AXES])
    first = 0.25
    widths = [first] + [(1 - first) / (len(head) - 1)] * (len(head) - 1)
    table = ax.table(cellText=rows, colLabels=head, colWidths=widths, bbox=(0, 0, 1, 1),
                     cellLoc="right", colLoc="center")
    table.auto_set_font_size(False)
    table.set_fontsize(10)
    for (r, c), cell in table.get_celld().items():
        if c == 0:
            cell.set_text_props(ha="left", color=f"C{(r - 1) % 10}" if r else "black")
    ax.set_title("RMS errors [um] (encoder: /joint_states; true: /mill/true_position; Ec "
                 "tangent line: the controllers' estimate, the others: distance to the path) "
                 "and the share of saturated ticks [%]", fontsize=10)


def _overlay(ax: Any, pages: list[PageData], labels: list[str], series: Any, title: str,
             ylabel: str, name: str) -> None:
    ax.set_label(name)
    span = max((float(d.t[-1] - d.t[0]) for d in pages if len(d.t) > 1), default=0.0)
    for k, (d, label) in enumerate(zip(pages, labels)):
        y = series(d)
        if y is not None:
            band(ax, d.t, y, f"C{k % 10}", label, alpha=0.3, span_s=span)
    ax.set_title(title, fontsize=10)
    ax.set_ylabel(ylabel)
    time_axis_label(ax)
    ax.legend(loc="upper right", fontsize=8)


def _spectra(ax: Any, pages: list[PageData], labels: list[str], key: str, title: str) -> None:
    ax.set_label(f"spectrum_{key}")
    peak, rate, n = 0.0, 0.0, 2
    tones: dict[tuple[float, str], Tone] = {}
    for k, (d, label) in enumerate(zip(pages, labels)):
        pos = d.position(key)
        if pos is None or not len(pos.spectrum[0]):
            continue
        f, a = pos.spectrum
        spectrum_line(ax, f, a, color=f"C{k % 10}", lw=0.9, label=label)
        peak = max(peak, float(a[1:].max()))
        rate, n = max(rate, d.spectrum_rate_hz), max(n, len(d.t))
        for t in d.info.tones:
            tones[(round(t.hz, 6), t.label)] = t
    ax.set_xscale("log")
    ax.set_yscale("log")
    if rate > 0:
        ax.set_xlim(rate / n, rate / 2)
        tone_marks(ax, list(tones.values()), rate)
    if peak > 0:
        ax.set_ylim(peak * 1e-5, peak * 3)
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("amplitude [um]")
    ax.grid(True, which="both", lw=0.3, alpha=0.5)
    ax.legend(loc="lower left", fontsize=8)


def compare_figure(runs: list[tuple[Any, dict[str, Any]]]) -> Any:
    """The comparison page of (run, metrics) pairs (axes named by label: table,
    contour_measured, contour_true, error_x.., spectrum_measured, spectrum_true)."""
    pages = [page_data(run, m) for run, m in runs]
    labels = compare_labels([m for _, m in runs])
    table_in = _ROW_IN * (len(pages) + 1)
    height = 14.0 + table_in
    fig = figure(16.0, height)
    table_bottom = 1 - (0.9 + table_in) / height  # below the title and the table's title
    _table(fig.add_axes((0.05, table_bottom, 0.935, table_in / height)), pages, labels)
    gs = fig.add_gridspec(3, 6, height_ratios=[1.1, 1.0, 1.3], left=0.05, right=0.985,
                          top=table_bottom - 0.7 / height, bottom=0.04, hspace=0.45,
                          wspace=0.45)

    def dist(key: str) -> Any:
        def f(d: PageData) -> Any:
            pos = d.position(key)
            return None if pos is None else pos.errors.distance * UM
        return f

    _overlay(fig.add_subplot(gs[0, 0:3]), pages, labels, dist("measured"),
             "contour error, encoder: distance of /joint_states to the path", "[um]",
             "contour_measured")
    _overlay(fig.add_subplot(gs[0, 3:6]), pages, labels, dist("true"),
             "contour error, true: distance of /mill/true_position to the path", "[um]",
             "contour_true")
    for i, a in enumerate(AXES):
        _overlay(fig.add_subplot(gs[1, 2 * i:2 * i + 2]), pages, labels,
                 lambda d, i=i: d.run.tracking[:, i] * UM,
                 f"tracking error E{a} = setpoint - encoder", f"E{a} [um]", f"error_{a}")
    _spectra(fig.add_subplot(gs[2, 0:3]), pages, labels, "measured",
             "contour error spectrum, encoder: amplitude [um] vs frequency [Hz]")
    _spectra(fig.add_subplot(gs[2, 3:6]), pages, labels, "true",
             "contour error spectrum, true: amplitude [um] vs frequency [Hz]")
    fig.suptitle("comparison: " + ", ".join(labels), fontsize=14, y=1 - 0.3 / height)
    return fig


def write_compare(runs: list[tuple[Any, dict[str, Any]]], out_png: Path) -> list[Path]:
    """Write the comparison page as out_png and out_png with .svg; the two paths."""
    return save(compare_figure(runs), Path(out_png))


