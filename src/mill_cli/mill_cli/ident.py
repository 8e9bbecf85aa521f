"""Identification of one axis from excitation bags (the service behind `millctl ident`).

Reads the applied command (V) and the encoder position (m) of the axis from each bag, the
experiment (multisine period, repetitions, lines) from the scenario stored in the bag,
averages the repetitions, fits the excited lines' response, refines in the time domain,
reports eq. 2.2 fits, and writes a machine-model file with the identified axes.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["identify_bags", "ident_document", "write_identified_model", "plot_ident",
           "format_ident", "fit_summary"]


def _experiment(bag: Path, axis: str):
    """(scenario, ExcitationSpec) of an experiment bag for `axis`, from its scenario message
    alone (the data is not read): refuses a bag that is no experiment on `axis`."""
    from mill_bag.bagio import scenario_text
    from mill_common.console import UserError
    from mill_control.specs import ExcitationSpec
    from mill_sim.scenario import parse_scenario, scenario_name_of_text

    text = scenario_text(bag)
    if not text:
        raise UserError(f"{bag}: the bag holds no scenario, so no experiment description")
    scn = parse_scenario(text, scenario_name_of_text(text, bag.name))
    spec = scn.controller
    if not isinstance(spec, ExcitationSpec):
        raise UserError(f"{bag}: not an excitation experiment (controller {spec.kind})")
    if axis not in spec.signals:
        raise UserError(f"{bag}: the experiment excites axis {', '.join(spec.signals)}, "
                        f"not {axis}")
    return scn, spec


def _record(bag: Path, axis: str):
    """(Record, scenario) of one experiment bag for `axis`."""
    from mill_bag.bagio import read_run
    from mill_common import contract as c
    from mill_common.console import UserError
    from mill_plant.identification import Record

    scn, spec = _experiment(bag, axis)
    run = read_run(bag, topics=[c.COMMANDS[axis].name])
    i = "xyz".index(axis)
    u, y = run.effort[:, i], run.measured[:, i]
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(y))):
        raise UserError(f"{bag}: axis {axis} has missing commands or measurements")
    ms = spec.signals[axis]
    need = ms.period_ticks * (ms.transient_periods + 2)
    if len(u) < need:
        raise UserError(f"{bag}: too few periods: {len(u) / ms.period_ticks:.2f} periods of "
                        f"{ms.period_ticks} ticks, need at least {ms.transient_periods + 2}")
    reps = min(ms.repetitions, len(u) // ms.period_ticks - ms.transient_periods)
    return Record(u, y, ms.period_ticks, reps, ms.transient_periods, tuple(ms.harmonics)), scn


def _merge(records: list) -> Any:
    """Several bags of one experiment: separate runs (each from rest), identified together."""
    from mill_plant.identification import Record

    first = records[0]
    for r in records[1:]:
        if r.harmonics != first.harmonics or r.period_ticks != first.period_ticks:
            raise ValueError("the bags excite different lines; give bags of one experiment")
    if len(records) == 1:
        return first
    p, t0 = first.period_ticks, first.transient_periods
    cut = [(t0 + r.repetitions) * p for r in records]
    return Record(tuple(r.u[:n] for r, n in zip(records, cut)),
                  tuple(r.y[:n] for r, n in zip(records, cut)), p, None, t0, first.harmonics)


def identify_bags(bags: list[Path], verify: list[Path], axis: str, n_poles: int,
                  n_zeros: int):
    """IdentResult and the experiment's rate from bags (errors are one line)."""
    from mill_common.console import log
    from mill_plant.identification import identify

    for b in [*bags, *verify]:  # every bag's experiment checked before any data is read
        _experiment(b, axis)
    log(f"ident {axis}: reading {len(bags) + len(verify)} bag(s)")
    recs, scns = zip(*(_record(b, axis) for b in bags))
    rec = _merge(list(recs))
    vrec = _merge([_record(b, axis)[0] for b in verify]) if verify else None
    rate = scns[0].rate_hz
    log(f"ident {axis}: fitting {n_poles} poles, {n_zeros} zeros to {len(rec.harmonics)} lines")
    try:
        res = identify(rec.u, rec.y, rate, rec.period_ticks, rec.repetitions,
                       rec.transient_periods, rec.harmonics, n_poles, n_zeros, verify=vrec)
    except ValueError as exc:  # the identification's checks of the user's orders and data
        from mill_common.console import UserError

        raise UserError(f"ident {axis}: {exc}") from None
    return res, scns[0]


def ident_document(res, axis: str) -> dict[str, Any]:
    """The JSON keys of `millctl ident --json` (num/den in um/V, roots in rad/s)."""
    from mill_common.console import root_pairs as _pairs

    lo, hi = res.band_rad_s
    return {
        "axis": axis,
        "fit_id_percent": res.fit_id_percent, "fit_val_percent": res.fit_val_percent,
        "fit_id_freq_percent": res.fit_id_freq_percent,
        "fit_val_freq_percent": res.fit_val_freq_percent,
        "num": [float(c) for c in res.num_um], "den": [float(c) for c in res.den],
        "poles": _pairs(res.poles), "zeros": _pairs(res.zeros),
        "pole_uncertainty": _pairs(res.pole_uncertainty),
        "zero_uncertainty": _pairs(res.zero_uncertainty),
        "in_band_poles": [bool(res.in_band(p)) for p in res.poles],
        "in_band_zeros": [bool(res.in_band(z)) for z in res.zeros],
        "band_rad_s": [lo, hi],
    }


def plot_ident(res, axis: str, out_dir: Path) -> list[Path]:
    """PNGs like the source's figures 2.8-2.19: time and frequency domain, id and val."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    um = 1e6
    fig, ax = plt.subplots(2, 1, figsize=(10, 7), sharex=True)
    for a, meas, sim, title, fit in (
            (ax[0], res.y_id_meas, res.y_id_sim, "identification", res.fit_id_percent),
            (ax[1], res.y_val_meas, res.y_val_sim, "verification", res.fit_val_percent)):
        if meas is None:
            a.set_visible(False)
            continue
        a.plot(res.t, meas * um, "k", lw=1, label="measured (period average)")
        a.plot(res.t, sim * um, "C3--", lw=1, label="simulated model")
        a.set_ylabel(f"{axis} position [um]")
        a.set_title(f"{axis.upper()} {title}: fit {fit:.2f} % (eq. 2.2)")
        a.legend(fontsize=8)
    ax[1].set_xlabel("time in period [s]")
    fig.tight_layout()
    paths.append(out_dir / f"ident_{axis}_time.png")
    fig.savefig(paths[-1], dpi=90)
    plt.close(fig)

    w = res.w
    wd = np.logspace(np.log10(w.min() / 3), np.log10(min(w.max() * 3, np.pi * res.rate_hz)),
                     400)
    g_dense = res.model().discretize(1.0 / res.rate_hz, "zoh").freqresp(wd)
    fig, ax = plt.subplots(2, 1, figsize=(10, 7), sharex=True)
    ax[0].loglog(wd, np.abs(g_dense) * um, "C3", lw=1, label="model")
    ax[0].loglog(w, np.abs(res.g_meas) * um, "ko", ms=4, label="identification data")
    ax[1].semilogx(wd, np.degrees(np.unwrap(np.angle(g_dense))), "C3", lw=1)
    ax[1].semilogx(w, np.degrees(np.unwrap(np.angle(res.g_meas))), "ko", ms=4)
    if res.g_val_meas is not None:
        ax[0].loglog(w, np.abs(res.g_val_meas) * um, "bs", ms=3, mfc="none",
                     label="verification data")
        ax[1].semilogx(w, np.degrees(np.unwrap(np.angle(res.g_val_meas))), "bs", ms=3,
                       mfc="none")
    ax[0].set_ylabel("|G| [um/V]")
    ax[1].set_ylabel("phase [deg]")
    ax[1].set_xlabel("frequency [rad/s]")
    val = res.fit_val_freq_percent
    ax[0].set_title(f"{axis.upper()} frequency response: fit {res.fit_id_freq_percent:.2f} % "
                    f"(id)" + (f", {val:.2f} % (val)" if val is not None else ""))
    ax[0].legend(fontsize=8)
    fig.tight_layout()
    paths.append(out_dir / f"ident_{axis}_freq.png")
    fig.savefig(paths[-1], dpi=90)
    plt.close(fig)
    return paths


def write_identified_model(fits: Mapping[str, Any], base_model: str | None, out: Path,
                           description: str | None = None) -> Path:
    """The base machine model with each axis of `fits` (axis -> IdentResult) replaced by its
    identified transfer function (m/V), written atomically to `out` with the fits noted."""
    from mill_common.machine import MachineModel, load_machine_model, write_machine_model

    base = load_machine_model(base_model)
    axes = dict(base.axes)
    notes = {}
    for axis, res in fits.items():
        axes[axis] = replace(axes[axis], num=tuple(float(c) for c in res.num),
                             den=tuple(float(c) for c in res.den))
        notes[axis] = [f"identified by millctl ident: {fit_summary(res)}"]
    if description is None:
        description = f"{base.description}; axis {''.join(fits)} identified"
    model = MachineModel(description, axes, str(out))
    return write_machine_model(model, out, model.description, notes)


def fit_summary(res: Any) -> str:
    """The eq. 2.2 fits of one identification in one line (percent)."""
    return (f"fit id {res.fit_id_percent:.2f} % time / {res.fit_id_freq_percent:.2f} % freq"
            + (f", val {res.fit_val_percent:.2f} % / {res.fit_val_freq_percent:.2f} %"
               if res.fit_val_percent is not None else ""))


def format_ident(doc: dict[str, Any]) -> str:
    def pct(v):
        return "-" if v is None else f"{v:.2f} %"

    lines = [f"axis {doc['axis']}: G(s) = num/den (um/V)",
             f"  num {doc['num']}", f"  den {doc['den']}",
             f"  fit (eq. 2.2) time: id {pct(doc['fit_id_percent'])}, val "
             f"{pct(doc['fit_val_percent'])};  frequency: id {pct(doc['fit_id_freq_percent'])}"
             f", val {pct(doc['fit_val_freq_percent'])}"]
    for kind in ("poles", "zeros"):
        for (re, im), (sr, si), band in zip(doc[kind], doc[f"{kind[:-1]}_uncertainty"],
                                            doc[f"in_band_{kind}"]):
            z = f"{re:.6g}" + (f" {'+' if im >= 0 else '-'} {abs(im):.6g}j" if im else "")
            lines.append(f"  {kind[:-1]} {z} rad/s  +- {abs(complex(sr, si)):.3g}"
                         f"{'' if band else '  (outside the excited band)'}")
    return "\n".join(lines)
