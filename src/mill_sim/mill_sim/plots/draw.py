"""Drawing helpers shared by the pages (matplotlib, Agg)."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Sequence
from typing import Any

import numpy as np

from mill_sim.plots.info import Tone
from mill_sim.plots.signal import alias_hz, envelope, envelope_bins, peak_decimate

__all__ = ["figure", "bins_of", "band", "time_axis_label", "spectrum_line", "tone_marks", "save"]

DPI = 100


def figure(width_in: float, height_in: float) -> Any:
    """A figure on the Agg canvas, outside pyplot (nothing global, nothing to close)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), dpi=DPI)
    FigureCanvasAgg(fig)
    return fig


def bins_of(ax: Any) -> int:
    """The axes' width in pixels at the page's resolution: one envelope bin per pixel."""
    fig = ax.figure
    return max(50, int(ax.get_position().width * fig.get_figwidth() * DPI))


def band(ax: Any, t: np.ndarray, y: np.ndarray, color: str, label: str,
         alpha: float = 0.35, ls: str = "-", span_s: float | None = None) -> Any:
    """y(t) as its min/max envelope per pixel column (a line of style `ls` when there are
    few samples); the artist carries `label` for the legend. `span_s`: the time the axes
    will span [s] when it is longer than this series (several runs overlaid)."""
    bins = bins_of(ax)
    if span_s and len(t) > 1 and span_s > t[-1] - t[0] > 0:
        bins = max(50, int(bins * (t[-1] - t[0]) / span_s))
    ok = np.isfinite(y)
    if np.count_nonzero(ok) <= 2 * bins:
        (line,) = ax.plot(t[ok], y[ok], color=color, lw=0.9, ls=ls, label=label)
        return line
    from matplotlib.colors import to_rgba

    n = envelope_bins(t, y, bins)
    tc, lo, hi = envelope(t, y, n)
    if n < bins and len(tc) > 1:  # bins of one period: hold each bin's range across it
        step = float(tc[1] - tc[0])
        tc = np.r_[tc - 0.5 * step, tc[-1] + 0.5 * step]
        lo, hi = np.r_[lo, lo[-1]], np.r_[hi, hi[-1]]
        art = ax.fill_between(tc, lo, hi, step="post", facecolor=to_rgba(color, alpha),
                              edgecolor=to_rgba(color, 0.9), lw=0.6, label=label)
        art.set_gid(f"envelope {step * 1e3:.0f} ms")
        return art
    art = ax.fill_between(tc, lo, hi, facecolor=to_rgba(color, alpha),
                          edgecolor=to_rgba(color, 0.9), lw=0.6, label=label)
    art.set_gid("envelope 1 px")
    return art


def time_axis_label(ax: Any) -> None:
    """The time axis' label, with the bin width where the axes' bands were binned wider than
    a pixel column (one period of an oscillation: see signal.envelope_bins)."""
    widths = sorted({c.get_gid().split()[1] for c in ax.collections
                     if (c.get_gid() or "").startswith("envelope ") and "px" not in c.get_gid()},
                    key=float)
    note = f"   (bands: min/max per {', '.join(widths)} ms, a period of the oscillation)" \
        if widths else ""
    ax.set_xlabel("time [s]" + note)


def spectrum_line(ax: Any, f: np.ndarray, a: np.ndarray, **kw: Any) -> Any:
    """An amplitude spectrum on log axes, peaks kept (log-spaced max decimation)."""
    fd, ad = peak_decimate(f, a)
    (line,) = ax.plot(fd, np.maximum(ad, 1e-12), **kw)
    return line


def tone_marks(ax: Any, tones: Sequence[Tone], rate_hz: float) -> list[Any]:
    """A dashed vertical line and its label at each tone (folded into [0, rate/2] when the
    spectrum's sampling is coarser than the loop's); the lines carry gid "tone"."""
    import math

    marks = []
    lo, hi = ax.get_xlim()
    for k, tone in enumerate(tones):
        hz = alias_hz(tone.hz, rate_hz)
        if not hz > 0:
            continue
        line = ax.axvline(hz, color="0.25", ls="--", lw=1.0, zorder=0)
        line.set_gid("tone")
        line.set_label(f"_tone {tone.label}")
        # the label on the side with room (log axis: by the decades either side)
        right = lo > 0 and math.log(hz / lo) > 0.7 * math.log(hi / lo)
        ax.text(hz, 0.97 - 0.09 * (k % 3), f" {tone.label} " if right else f" {tone.label}",
                transform=ax.get_xaxis_transform(), fontsize=8, va="top",
                ha="right" if right else "left", color="0.15",
                bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.7, "pad": 1})
        marks.append(line)
    return marks


def save(fig: Any, png: Any) -> list[Any]:
    """Write the figure as PNG and, beside it, SVG; the two paths. Each file is written to
    a temporary name beside it, then renamed over it: never through a symbolic link, and a
    failed write leaves no partial file."""
    png.parent.mkdir(parents=True, exist_ok=True)
    svg = png.with_suffix(".svg")
    _save_as(fig, png, "png", dpi=DPI)
    _save_as(fig, svg, "svg")
    return [png, svg]


def _save_as(fig: Any, path: Any, fmt: str, **kw: Any) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fig.savefig(fh, format=fmt, **kw)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
