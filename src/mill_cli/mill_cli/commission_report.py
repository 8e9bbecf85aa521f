"""The commissioning report: PNG pages of what the experiments found and what came of it.

1. `1_frequency_response.png`: per axis the measured response at the identification lines
   (with its 1-sigma from the repetitions), the verification lines, the probe, and the
   identified model (magnitude and phase);
2. `2_coupling.png`: the 3x3 response |G_ij| at each input's lines, with the peak ratios;
3. `3_disturbance.png`: the spectrum of the disturbance the quiet hold measured, per axis,
   with the tones found;
4. `4_margins.png`: per axis the sensitivity |S| of the commissioned loop K (1 + R) on the
   identified model and on the sampled plants, with PM, GM and modulus margin;
5. `5_benchmark.png`: the benchmark's contour error over time beside the floor.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mill_common.contract import AXES

__all__ = ["write_report"]

UM = 1e6


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _frequency_page(plt: Any, idents: Mapping[str, Any], probes: Mapping[str, Any],
                    out: Path) -> None:
    fig, ax = plt.subplots(2, 3, figsize=(15, 8), sharex="col")
    for j, a in enumerate(AXES):
        res = idents[a].result
        w = res.w
        wd = np.geomspace(min(w.min(), probes[a].w.min()) / 2,
                          min(w.max() * 2, np.pi * res.rate_hz), 500)
        g = res.model().discretize(1.0 / res.rate_hz, "zoh").freqresp(wd)
        sd = np.sqrt(np.nan_to_num(res.g_var.real, nan=0.0))
        m, p = ax[0, j], ax[1, j]
        pr = probes[a]
        ok = pr.reliable
        m.loglog(pr.w[ok], np.abs(pr.g[ok]) * UM, ".", color="0.6", ms=3, label="probe")
        m.errorbar(w, np.abs(res.g_meas) * UM, yerr=sd * UM, fmt="ko", ms=3,
                   label="identification (1 sigma)")
        if res.g_val_meas is not None:
            m.loglog(w, np.abs(res.g_val_meas) * UM, "bs", ms=3, mfc="none",
                     label="verification")
        m.loglog(wd, np.abs(g) * UM, "C3", lw=1, label="identified model")
        m.set_xscale("log")
        m.set_yscale("log")
        n, z = len(res.poles), len(res.zeros)
        m.set_title(f"{a.upper()}: {n} poles, {z} zeros; verification fit "
                    f"{res.fit_val_percent:.2f} % (time), {res.fit_val_freq_percent:.2f} % "
                    f"(freq)", fontsize=9)
        m.set_ylabel("|G| [um/V]")
        m.legend(fontsize=7)
        p.semilogx(pr.w[ok], np.degrees(np.unwrap(np.angle(pr.g[ok]))), ".", color="0.6",
                   ms=3)
        p.semilogx(w, np.degrees(np.unwrap(np.angle(res.g_meas))), "ko", ms=3)
        p.semilogx(wd, np.degrees(np.unwrap(np.angle(g))), "C3", lw=1)
        p.set_ylabel("phase [deg]")
        p.set_xlabel("frequency [rad/s]")
    fig.tight_layout()
    fig.savefig(out, dpi=80)
    plt.close(fig)


def _coupling_page(plt: Any, frf: Mapping[tuple[str, str], np.ndarray],
                   lines: Mapping[str, np.ndarray], ratios: Sequence[Sequence[float]],
                   out: Path) -> None:
    fig, ax = plt.subplots(3, 3, figsize=(12, 10), sharex=True)
    for i, b in enumerate(AXES):
        for j, a in enumerate(AXES):
            g = frf.get((b, a))
            if g is None:
                continue
            ax[i, j].loglog(lines[a], np.abs(g) * UM, "k.-" if i == j else "C0.", ms=3)
            ax[i, j].set_title(f"{b} per volt on {a}: peak gain ratio {ratios[i][j]:.3g}",
                               fontsize=9)
            if j == 0:
                ax[i, j].set_ylabel("|G| [um/V]")
            if i == 2:
                ax[i, j].set_xlabel("frequency [rad/s]")
    fig.suptitle("3x3 frequency response (rows: output axis, columns: excited axis)")
    fig.tight_layout()
    fig.savefig(out, dpi=80)
    plt.close(fig)


def _disturbance_page(plt: Any, dist: Any, rate_hz: float, out: Path) -> None:
    d = dist.residual
    n = len(d)
    win = np.hanning(n)
    w = 2 * np.pi * np.fft.rfftfreq(n, 1.0 / rate_hz)
    fig, ax = plt.subplots(3, 1, figsize=(11, 9), sharex=True)
    for i, a in enumerate(AXES):
        x = d[:, i] - np.mean(d[:, i])
        spec = np.abs(np.fft.rfft(x * win)) * 4.0 / n
        ax[i].loglog(w[1:], np.maximum(spec[1:], 1e-15) * UM, "k", lw=0.6)
        for t in dist.tones:
            ax[i].axvline(t.frequency_rad_s, color="C3", lw=0.8, ls="--")
            ax[i].annotate(f"{t.frequency_rad_s:.2f} rad/s: {t.amplitude_m[i] * UM:.3g} um",
                           (t.frequency_rad_s, max(t.amplitude_m[i] * UM, 1e-6)),
                           fontsize=8, color="C3")
        ax[i].set_ylabel(f"{a} amplitude [um]")
        ax[i].set_title(f"{a.upper()}: noise left {dist.noise_m[i] * UM:.4g} um RMS",
                        fontsize=9)
    ax[-1].set_xlabel("frequency [rad/s]")
    fig.suptitle("the disturbance measured in the quiet hold (the identified loop's part "
                 "removed)")
    fig.tight_layout()
    fig.savefig(out, dpi=80)
    plt.close(fig)


def _margins_page(plt: Any, loops: Mapping[str, Any], design: Any, out: Path) -> None:
    fig, ax = plt.subplots(1, 3, figsize=(15, 5))
    for j, a in enumerate(AXES):
        nominal, samples, dt = loops[a]
        w = np.geomspace(1e-2, np.pi / dt, 600)
        for lw in samples:
            ax[j].loglog(w, np.abs(1.0 / (1.0 + lw(w))), color="0.8", lw=0.5)
        ax[j].loglog(w, np.abs(1.0 / (1.0 + nominal(w))), "k", lw=1.2)
        f = design.axes[a].figures
        mm = f["modulus_margin"]
        ax[j].axhline(1.0 / mm, color="C3", ls="--", lw=0.8)
        ax[j].set_title(f"{a.upper()}: PM {f['phase_margin_deg']:.1f} deg, GM "
                        f"{f['gain_margin_db']:.1f} dB, modulus margin {mm:.2f}, crossover "
                        f"{f['crossover_rad_s']:.0f} rad/s", fontsize=9)
        ax[j].set_xlabel("frequency [rad/s]")
        ax[j].set_ylabel("|S| (grey: sampled plants)")
    fig.tight_layout()
    fig.savefig(out, dpi=80)
    plt.close(fig)


def _benchmark_page(plt: Any, run: Any, floor_um: float, rms_um: float, out: Path) -> None:
    t = (run.stamps_ns - run.stamps_ns[0]) * 1e-9
    fig, ax = plt.subplots(figsize=(11, 4.5))
    ax.plot(t, run.contour_magnitude * UM, "k", lw=0.5, label=f"Ec (RMS {rms_um:.3g} um)")
    ax.axhline(floor_um, color="C3", ls="--", label=f"floor from rest (RMS {floor_um:.3g} um)")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("contour error [um]")
    ax.set_title(f"benchmark on the machine: Ec {rms_um:.3g} um, {rms_um / floor_um:.2f} x "
                 f"the floor" if floor_um > 0 else f"benchmark: Ec {rms_um:.3g} um")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=80)
    plt.close(fig)


def write_report(out: Path, idents: Mapping[str, Any], probes: Mapping[str, Any],
                 frf: Mapping[tuple[str, str], np.ndarray], lines: Mapping[str, np.ndarray],
                 ratios: Sequence[Sequence[float]], dist: Any, rate_hz: float,
                 loops: Mapping[str, Any], design: Any, bench_run: Any, floor_um: float,
                 rms_um: float) -> list[Path]:
    """Write the report's pages into `out` (a new directory); return their paths."""
    plt = _plt()
    out.mkdir(parents=True, exist_ok=True)
    pages = [out / f for f in ("1_frequency_response.png", "2_coupling.png",
                               "3_disturbance.png", "4_margins.png", "5_benchmark.png")]
    _frequency_page(plt, idents, probes, pages[0])
    _coupling_page(plt, frf, lines, ratios, pages[1])
    _disturbance_page(plt, dist, rate_hz, pages[2])
    _margins_page(plt, loops, design, pages[3])
    _benchmark_page(plt, bench_run, floor_um, rms_um, pages[4])
    return pages
