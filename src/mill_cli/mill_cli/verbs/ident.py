"""`millctl ident BAG... --axis A --poles N --zeros M`: identify one axis from bags."""

from __future__ import annotations

import argparse
from pathlib import Path

from mill_common.console import emit_json, log

ORDER = 70


def register(sub: argparse._SubParsersAction) -> None:
    s = sub.add_parser(
        "ident", help="identify an axis's transfer function from excitation bags",
        description="Estimate a continuous transfer function (um/V) of AXIS from bags of "
        "excitation experiments (e.g. `millctl run ident_x --mode offline`): average the "
        "repetitions, fit the excited lines, refine in the time domain; report eq. 2.2 fits "
        "on identification and --verify data, in the time and frequency domains; write a "
        "machine-model file with the identified axis (the other axes from --model).")
    s.add_argument("bags", nargs="+", metavar="BAG", help="identification bag(s)")
    s.add_argument("--verify", nargs="+", metavar="BAG", default=[],
                   help="verification bag(s): same lines, other amplitudes")
    s.add_argument("--axis", required=True, choices=("x", "y", "z"))
    s.add_argument("--poles", type=int, required=True, help="number of poles")
    s.add_argument("--zeros", type=int, required=True, help="number of zeros")
    s.add_argument("--model", default=None,
                   help="machine model the other axes are taken from (default: shipped)")
    s.add_argument("--out", default=None,
                   help="machine-model file to write (default: bags/identified_<axis>.yaml)")
    s.add_argument("--no-plots", action="store_true", help="do not write PNG plots")
    s.add_argument("--json", action="store_true", help="print the results as JSON on stdout")
    s.set_defaults(func=cmd_ident)


def cmd_ident(args: argparse.Namespace) -> int:
    from mill_bag.output import check_writable_file
    from mill_cli.ident import (
        format_ident,
        ident_document,
        identify_bags,
        plot_ident,
        write_identified_model,
    )
    from mill_common.console import UserError

    if args.poles < 1:
        raise UserError(f"--poles: must be >= 1, got {args.poles}")
    if not 0 <= args.zeros < args.poles:
        raise UserError(f"--zeros: must be in 0..{args.poles - 1} (a strictly proper model), "
                        f"got {args.zeros}")
    out = Path(args.out) if args.out else Path.cwd() / "bags" / f"identified_{args.axis}.yaml"
    check_writable_file(out)
    res, _ = identify_bags([Path(b) for b in args.bags], [Path(b) for b in args.verify],
                           args.axis, args.poles, args.zeros)
    write_identified_model({args.axis: res}, args.model, out)
    log(f"ident {args.axis}: model written to {out}")
    if not args.no_plots:
        for png in plot_ident(res, args.axis, out.parent / f"{out.stem}_plots"):
            log(f"plot: {png}")
    doc = ident_document(res, args.axis)
    doc["model_file"] = str(out)
    if args.json:
        emit_json(doc)
    else:
        print(format_ident(doc))
    return 0
