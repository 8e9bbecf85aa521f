"""`millctl synth --out FILE`: mixed-sensitivity H-infinity synthesis into a controller file."""

from __future__ import annotations

import argparse
from pathlib import Path

from mill_cli.verbs._args import parse_axes
from mill_common.console import UserError, emit_json

ORDER = 60


def register(sub: argparse._SubParsersAction) -> None:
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


def cmd_synth(args: argparse.Namespace) -> int:
    from mill_bag.output import check_writable_file
    from mill_cli.synth import synthesize_axes
    from mill_common.machine import load_machine_model

    axes = parse_axes(args.axes)
    out = Path(args.out)
    if out.exists() and not args.force:
        raise UserError(f"output file exists (use --force to replace it): {out}")
    if args.gamma_factor is not None and not args.gamma_factor >= 1.0:
        raise UserError(f"--gamma-factor must be >= 1, got {args.gamma_factor}")
    if not args.time_limit_s > 0:
        raise UserError(f"--time-limit-s must be > 0, got {args.time_limit_s}")
    check_writable_file(out)
    try:
        doc = synthesize_axes(load_machine_model(args.model), args.weights, axes, out,
                              args.gamma_factor, args.time_limit_s, args.rate_hz)
    except TimeoutError as exc:  # the synthesis's own time limit
        raise UserError(str(exc)) from None
    if args.json:
        emit_json({"file": str(out), "axes": doc})
    else:
        print(f"wrote {out}")
    return 0
