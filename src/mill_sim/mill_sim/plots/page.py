"""One bag's report page: the path with its error magnified, errors and commands vs time,
contour errors, the error spectra and the run's (and part's) figures."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from mill_common.contract import AXES
from mill_sim.metrics import SOURCE_RMS_UM
from mill_sim.plots.data import UM, PageData, Position, page_data
from mill_sim.plots.draw import (
    band,
    bins_of,
    figure,
    save,
    spectrum_line,
    time_axis_label,
    tone_marks,
)
from mill_sim.plots.signal import envelope, minmax_indices

__all__ = ["page_figure", "write_page", "MEASURED_NOTE", "TRUE_NOTE"]

MM = 1e3
MEASURED_NOTE = ("measured (encoder) = /joint_states: the encoder reading, output disturbance "
                 "and quantisation included; what the controllers and every error panel use")
TRUE_NOTE = ("true = /mill/true_position: the simulated plant output before the disturbance "
             "and quantisation (simulation only)")
_AXIS_COLOR = {"x": "C0", "y": "C1", "z": "C2"}
_WIDTH = 52  # characters of a line of the figures panel
_ZOOM = 0.25  # a command peak below this share of the limit is drawn at its own scale


def _f(v: Any, digits: int = 2) -> str:
    return f"{v:.{digits}f}" if isinstance(v, (int, float)) and math.isfinite(v) else "-"


def _legend(ax: Any, loc: str, ncol: int = 1) -> None:
    """The axes' legend, if anything in it carries a label."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc=loc, fontsize=8, ncol=ncol)


def _nice_below(x: float) -> float:
    """The largest 1, 2, 5 x 10^k at most x (x > 0)."""
    k = 10.0 ** math.floor(math.log10(x))
    return next(m * k for m in (5, 2, 1) if m * k <= x * (1 + 1e-12))


def _path_panel(ax: Any, d: PageData, pos: Position | None, key: str) -> None:
    from mpl_toolkits.axes_grid1.anchored_artists import (  # type: ignore[import-untyped]
        AnchoredSizeBar,
    )

    ax.set_label(f"path_{key}")
    plane = d.plane
    step = max(1, len(d.path.points) // 6000)
    uv = plane.uv(d.path.points[::step]) * MM
    ax.plot(uv[:, 0], uv[:, 1], "k--", lw=1.0, label="desired path", zorder=3)
    ax.plot(*uv[0], "ko", ms=4, zorder=4, label="start")
    ax.set_xlabel(f"{plane.u_label} [mm]")
    ax.set_ylabel(f"{plane.v_label} [mm]")
    ax.set_aspect("equal", adjustable="datalim")
    if pos is None:
        ax.set_title("true position: not in this bag")
        ax.text(0.5, 0.5, "no /mill/true_position in this bag\n(a run on hardware has no "
                "ground truth)", transform=ax.transAxes, ha="center", va="center")
        _legend(ax, "upper right")
        return
    e = pos.errors
    across = e.path_frame(plane)
    ok = np.all(np.isfinite(across), axis=1)
    keep = np.flatnonzero(ok)[minmax_indices(across[ok, 0], 4000)]
    m = e.magnified_uv(plane, pos.factor)[keep] * MM
    color = "C3" if pos.key == "measured" else "C4"
    ax.plot(m[:, 0], m[:, 1], color=color, lw=0.8,
            label=f"{pos.label}, error x {pos.factor}", zorder=2)
    ax.set_title(f"{pos.label} position, {pos.topic}\ndesired path and the position with "
                 f"its normal error x {pos.factor}", fontsize=10)
    ax.text(0.02, 0.98, f"error x {pos.factor}", transform=ax.transAxes, fontsize=15,
            fontweight="bold", va="top", ha="left", color=color, gid="factor")
    inplane = np.linalg.norm(e.in_plane(plane)[ok], axis=1) * UM
    out = np.abs(across[ok, 1]) * UM
    if inplane.size and float(np.percentile(inplane, 99)) > 0:
        ref = _nice_below(float(np.percentile(inplane, 99)))
        bar = AnchoredSizeBar(ax.transData, ref * 1e-6 * pos.factor * MM,
                              f"{ref:g} um of error", "lower left", pad=0.4, color=color,
                              frameon=False, size_vertical=0, fontproperties={"size": 9})
        ax.add_artist(bar)
    if out.size:
        ax.text(0.98, 0.02, f"out of the plane (not drawn):\nRMS {_f(np.sqrt(np.mean(out**2)))}"
                f" um, max {_f(float(out.max()))} um", transform=ax.transAxes, fontsize=8,
                ha="right", va="bottom")
    _legend(ax, "upper right")


def _figures_text(d: PageData) -> str:
    m = d.metrics
    rms, mx, sat = m["rms_um"], m["max_um"], m["saturation_percent"]
    rows = [("Ex (encoder)", "x"), ("Ey (encoder)", "y"), ("Ez (encoder)", "z"),
            ("Ec tangent line (encoder)", "contour"),
            ("Ec distance to path (encoder)", "measured_contour"),
            ("Ec distance to path (true)", "true_contour")]
    lines = [f"{'error [um]':<31}{'RMS':>9}{'max':>9}"]
    lines += [f"{label:<31}{_f(rms.get(k, math.nan)):>9}{_f(mx.get(k, math.nan)):>9}"
              for label, k in rows]
    src = SOURCE_RMS_UM.get(d.name)
    if src:
        lines.append("source RMS: " + ", ".join(f"E{a} {v:.2f}" for a, v in
                                               zip(("x", "y", "z", "c"), src)))
    lines.append("saturated [% of ticks]: " + "  ".join(f"{a} {_f(sat[a], 1)}" for a in AXES))
    part = m.get("part")
    if part:
        lines += [""] + _part_lines(part, d.run.true_position is not None)
    lines += [""] + _wrapped(f"controller: {d.info.controller or '?'}", _WIDTH)
    lines += [
              f"rate {_f(d.info.rate_hz, 0)} Hz, {len(d.t)} ticks"
              + (f" drawn (1 in {round(d.info.rate_hz / d.spectrum_rate_hz)})"
                 if d.thinned else "") + f", {_f(d.t[-1] if len(d.t) else 0.0, 1)} s",
              f"machine: {d.info.machine or '?'}"]
    dist = d.info.disturbance
    lines += _wrapped("disturbance: " + dist, _WIDTH)
    lines += _wrapped(f"path panels: in {d.plane.describe()}; the normal error in that plane "
                      "magnified, its part out of the plane stated", _WIDTH)
    for p in d.info.problems:
        lines += _wrapped("note: " + p, _WIDTH)
    faults = m.get("faults") or []
    if faults:
        lines.append("FAULT: " + ", ".join(f"{f['code']} {f['axis']}" for f in faults[:4]))
    return "\n".join(lines)


def _wrapped(text: str, width: int) -> list[str]:
    import textwrap

    return textwrap.wrap(text, width, subsequent_indent="  ") or [text]


def _part_lines(p: dict[str, Any], true: bool) -> list[str]:
    who = "true tool position" if true else "encoder position"
    out = [f"part: {p['kind']} ({who})"]
    if p["kind"] == "circle":
        out.append(f"  diameter {_f(p['diameter_um'])} um, error "
                   f"{_f(p['diameter_error_percent'], 3)} %")
        out.append(f"    (programmed {_f(p.get('programmed_diameter_um'))} um)")
        out.append(f"  roundness {_f(p['roundness_um'])} um")
        if p.get("inner_edge_diameter_um") is not None:
            out.append(f"  groove edges: inner {_f(p['inner_edge_diameter_um'])}, outer "
                       f"{_f(p['outer_edge_diameter_um'])} um")
    elif p["kind"] == "square":
        sides = ", ".join(_f(s) for s in p["side_lengths_um"])
        out.append(f"  sides {sides} um")
        out.append(f"  worst side error {_f(p['side_error_percent'], 3)} % (programmed "
                   f"{_f(p.get('programmed_side_um'))} um)")
        out.append(f"  corner error {_f(p['corner_error_um'])} um")
    out.append(f"  oscillation {_f(p.get('oscillation_hz'))} Hz, "
               f"{_f(p.get('oscillation_um'), 4)} um")
    return out


def _error_panel(ax: Any, d: PageData, i: int) -> None:
    a = AXES[i]
    ax.set_label(f"error_{a}")
    band(ax, d.t, d.run.tracking[:, i] * UM, _AXIS_COLOR[a], f"E{a} (encoder)")
    rms = d.metrics["rms_um"].get(a, math.nan)
    ax.set_title(f"tracking error E{a} = setpoint - encoder: RMS {_f(rms)} um", fontsize=10)
    ax.set_ylabel(f"E{a} [um]")
    ax.axhline(0.0, color="0.6", lw=0.5)
    time_axis_label(ax)
    _legend(ax, "upper right")


def _command_panel(ax: Any, d: PageData, i: int) -> None:
    a = AXES[i]
    ax.set_label(f"command_{a}")
    u = d.run.effort[:, i]
    band(ax, d.t, u, _AXIS_COLOR[a], f"u{a} (command)")
    sat = d.metrics["saturation_percent"][a]
    limit = d.info.limits_v.get(a)
    peak = float(np.nanmax(np.abs(u))) if np.any(np.isfinite(u)) else 0.0
    zoomed = limit is not None and 0 < peak <= _ZOOM * limit  # the limit off scale
    if limit is not None:
        label = f"amplifier limit +-{limit:g} V" + (" (off scale)" if zoomed else "")
        for sign in (1, -1):
            ax.axhline(sign * limit, color="C3", ls="--", lw=1.0,
                       label=label if sign > 0 else "_limit")
        flag = d.run.saturated[:, i].astype(float)
        if np.any(flag) and len(d.t):
            tc, _, hi = envelope(d.t, flag, bins_of(ax))
            ax.fill_between(tc, -1.08 * limit, 1.08 * limit, where=hi > 0, color="C3",
                            alpha=0.12, lw=0, step="mid", label="saturated")
        ax.set_ylim(-1.15 * limit, 1.15 * limit)
    if zoomed or (limit is None and peak > 0):  # the command at its own scale
        ax.set_ylim(-1.3 * peak, 1.3 * peak)
    ax.set_title(f"command u{a} [V]: peak {peak:.2f} V, saturated {sat:.1f} % of ticks",
                 fontsize=10)
    ax.set_ylabel(f"u{a} [V]")
    time_axis_label(ax)
    _legend(ax, "upper right")


def _contour_panel(ax: Any, d: PageData, key: str) -> None:
    ax.set_label(f"contour_{key}")
    pos = d.position(key)
    ax.set_ylabel("contour error [um]")
    if key == "measured":
        band(ax, d.t, d.run.contour_magnitude * UM, "C0", "Ec tangent line (encoder)")
        title = (f"contour error, encoder: RMS Ec {_f(d.metrics['rms_um']['contour'])} um "
                 f"(tangent line), {_f(d.metrics['rms_um'].get('measured_contour'))} um "
                 "(distance to the path)")
    else:
        title = f"contour error, true: RMS {_f(d.metrics['rms_um']['true_contour'])} um " \
                "(distance of the true position to the path)"
    if pos is not None:
        band(ax, d.t, pos.errors.distance * UM, "C3" if key == "measured" else "C4",
             f"distance to the path, {pos.label}", ls="--" if key == "measured" else "-")
    else:
        ax.text(0.5, 0.5, "no /mill/true_position in this bag", transform=ax.transAxes,
                ha="center", va="center")
        title = "contour error, true: not in this bag"
    ax.set_title(title, fontsize=10)
    ax.set_ylim(bottom=0.0)
    time_axis_label(ax)
    _legend(ax, "upper right")


def _spectrum_panel(ax: Any, d: PageData) -> None:
    ax.set_label("spectrum")
    peak = 0.0
    for i, a in enumerate(AXES):
        f, amp = d.axis_spectra[i]
        if len(f):
            spectrum_line(ax, f, amp, color=_AXIS_COLOR[a], lw=0.7, alpha=0.8,
                          label=f"E{a} (encoder)")
            peak = max(peak, float(amp[1:].max()))
    floor = []
    for pos in d.positions:
        f, amp = pos.spectrum
        if len(f):
            true = pos.key == "true"
            spectrum_line(ax, f, amp, color="C4" if true else "C3", lw=0.9 if true else 1.2,
                          ls="--" if true else "-", label=f"contour error, {pos.label}")
            peak = max(peak, float(amp[1:].max()))
            floor.append(float(np.percentile(amp[1:], 5)))
    rate = d.spectrum_rate_hz
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlim(rate / max(len(d.t), 2), rate / 2)
    tone_marks(ax, d.info.tones, rate)
    if d.info.noise_band_hz:
        ax.axvspan(0, d.info.noise_band_hz, color="0.85", alpha=0.4, lw=0,
                   label=f"measurement-noise band (to {d.info.noise_band_hz:g} Hz)")
    if peak > 0:  # down to the floor of the contour error's spectrum, within 3-7 decades
        bottom = min(floor) / 3 if floor else peak * 1e-5
        ax.set_ylim(float(np.clip(bottom, peak * 1e-7, peak * 1e-3)), peak * 3)
    ax.set_xlabel("frequency [Hz]  (rad/s = 2 pi x Hz)")
    ax.set_ylabel("amplitude [um]")
    thin = (f"; 1 tick in {round(d.info.rate_hz / rate)} drawn: Nyquist {rate / 2:g} Hz"
            if d.thinned else "")
    ax.set_title("error spectra: amplitude of a sinusoid [um] vs frequency [Hz] (whole run, "
                 "Hann window" + thin + ")\ncontour error: across the path and out of its "
                 "plane combined; dashed: the scenario's disturbance tones", fontsize=10)
    ax.grid(True, which="both", lw=0.3, alpha=0.5)
    _legend(ax, "lower left", ncol=3)


def page_figure(run: Any, metrics: dict[str, Any]) -> Any:
    """The page of one run (a matplotlib Figure; axes named by their label: path_measured,
    path_true, figures, error_x.., command_x.., contour_measured, contour_true,
    spectrum)."""
    d = page_data(run, metrics)
    fig = figure(16.0, 20.0)
    gs = fig.add_gridspec(5, 6, height_ratios=[2.7, 1, 1, 1, 1.4], left=0.05, right=0.985,
                          top=0.92, bottom=0.035, hspace=0.5, wspace=0.45)
    _path_panel(fig.add_subplot(gs[0, 0:2]), d, d.position("measured"), "measured")
    _path_panel(fig.add_subplot(gs[0, 2:4]), d, d.position("true"), "true")
    ax = fig.add_subplot(gs[0, 4:6])
    ax.set_label("figures")
    ax.axis("off")
    ax.set_title("figures of the run", fontsize=10)
    ax.text(0.0, 1.0, _figures_text(d), transform=ax.transAxes, family="monospace",
            fontsize=10, va="top", ha="left")
    for i in range(3):
        _error_panel(fig.add_subplot(gs[1, 2 * i:2 * i + 2]), d, i)
        _command_panel(fig.add_subplot(gs[2, 2 * i:2 * i + 2]), d, i)
    _contour_panel(fig.add_subplot(gs[3, 0:3]), d, "measured")
    _contour_panel(fig.add_subplot(gs[3, 3:6]), d, "true")
    _spectrum_panel(fig.add_subplot(gs[4, :]), d)
    rms = metrics["rms_um"]
    fig.suptitle(f"{d.name}: RMS Ex {_f(rms['x'])}, Ey {_f(rms['y'])}, Ez {_f(rms['z'])}, "
                 f"Ec {_f(rms['contour'])} um (encoder); true Ec {_f(rms['true_contour'])} um",
                 fontsize=14, y=0.985)
    fig.text(0.5, 0.962, MEASURED_NOTE + "\n" + TRUE_NOTE, ha="center", va="center",
             fontsize=9)
    return fig


def write_page(run: Any, metrics: dict[str, Any], out_png: Path) -> list[Path]:
    """Write the page as out_png and out_png with .svg; the two paths."""
    return save(page_figure(run, metrics), Path(out_png))
