"""`millctl synth`: mixed-sensitivity H-infinity synthesis into a controller file."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any


def add_synth_parser(sub: argparse._SubParsersAction) -> None:
    s = sub.add_parser(
        "synth", help="synthesise H-infinity controllers (mixed sensitivity) into a file",
        description="Synthesise mixed-sensitivity H-infinity controllers for the machine "
        "model's axes from a weights file, verify the achieved norm on a dense frequency "
        "grid, gate each loop at --rate-hz, and write a controller file that scenarios "
        "(controller: {type: hinf, file: PATH}) and the controller nodes load.")
    s.add_argument("--axes", default="xyz", help="axes to synthesise (default xyz)")
    s.add_argument("--weights", default="thesis_weights",
                   help="weights file or shipped name (default thesis_weights)")
    s.add_argument("--model", default=None, help="machine model file (default: shipped)")
    s.add_argument("--gamma-factor", type=float, default=None,
                   help="gamma = factor * gamma_opt for every axis (overrides the file)")
    s.add_argument("--time-limit-s", type=float, default=60.0,
                   help="maximum synthesis time per axis (s)")
    s.add_argument("--rate-hz", type=float, default=1000.0,
                   help="control rate at which the gate checks the loops (Hz)")
    s.add_argument("--out", required=True, help="controller file to write (YAML)")
    s.add_argument("--force", action="store_true", help="overwrite an existing --out")
    s.add_argument("--json", action="store_true", help="print the results as JSON on stdout")
    s.set_defaults(func=cmd_synth)


def synthesize_axes(model, weights_name: str, axes: list[str], out: Path,
                    gamma_factor: float | None = None, time_limit_s: float = 60.0,
                    rate_hz: float = 1000.0) -> dict[str, Any]:
    """Synthesise, verify and gate each axis; write the controller file; return the figures."""
    from mill_bringup.cli import log
    from mill_common.config import ConfigError
    from mill_control.gate import check_axis, enforce
    from mill_control.hinf import LtiAxisController
    from mill_control.synthesis import synthesize, write_controller_file
    from mill_control.weights_file import load_weights_file

    weights = load_weights_file(weights_name)
    results, doc = {}, {}
    for a in axes:
        if a not in weights:
            raise ConfigError(f"weights file has no axis {a}")
        w = weights[a]
        gf = gamma_factor if gamma_factor is not None else w.gamma_factor
        ax = model.axes[a]
        num_um = [c * 1e6 for c in ax.num]  # m/V -> um/V: the weights are defined for um
        log(f"synth {a}: gamma factor {gf:g}, time limit {time_limit_s:g} s")
        r = synthesize(num_um, ax.den, w.weights, gamma_factor=gf, time_limit_s=time_limit_s)
        ctrl = LtiAxisController(r.controller_si, rate_hz, limit_v=ax.command_limit_v)
        gate = enforce(check_axis(ax.discrete(rate_hz), ctrl.discrete, axis=a))
        fig = gate.axes[a]
        log(f"synth {a}: gamma_opt {r.gamma_opt:.6g}, gamma {r.gamma:.6g}, achieved "
            f"{r.achieved_norm:.6g} (grid), order {r.controller.order}, {r.elapsed_s:.2f} s; "
            f"gate at {rate_hz:g} Hz: PM {fig.phase_margin_deg:.1f} deg, "
            f"GM {fig.gain_margin_db:.1f} dB, crossover {fig.crossover_rad_s:.4g} rad/s")
        for warning in gate.warnings:
            log(f"gate warning: {warning}")
        results[a] = r
        doc[a] = _result_doc(r, fig)
    write_controller_file(results, out, description=f"synthesised from {weights_name} for "
                          f"{model.source}")
    log(f"controller file written: {out}")
    return doc


def cmd_synth(args: argparse.Namespace) -> int:
    from mill_bringup.cli import UserError
    from mill_plant.model import load_machine_model

    axes = list(dict.fromkeys(args.axes))
    if not axes or any(a not in "xyz" for a in axes):
        raise UserError(f"--axes: expected letters from xyz, got {args.axes!r}")
    out = Path(args.out)
    if out.exists() and not args.force:
        raise UserError(f"output file exists (use --force to replace it): {out}")
    if args.gamma_factor is not None and not args.gamma_factor >= 1.0:
        raise UserError(f"--gamma-factor must be >= 1, got {args.gamma_factor}")
    doc = synthesize_axes(load_machine_model(args.model), args.weights, axes, out,
                          args.gamma_factor, args.time_limit_s, args.rate_hz)
    if args.json:
        print(json.dumps({"file": str(out), "axes": doc}, indent=2))
    else:
        print(f"wrote {out}", file=sys.stdout)
    return 0


def _result_doc(r, fig) -> dict[str, Any]:
    from mill_bringup.report import root_pairs as _pairs

    return {
        "gamma_opt": r.gamma_opt, "gamma": r.gamma, "achieved_norm": r.achieved_norm,
        "order": r.controller.order, "elapsed_s": r.elapsed_s,
        "zeros": _pairs(r.zeros), "poles": _pairs(r.poles), "gain_v_per_um": r.gain,
        "phase_margin_deg": fig.phase_margin_deg, "gain_margin_db": fig.gain_margin_db,
        "crossover_rad_s": fig.crossover_rad_s,
    }
