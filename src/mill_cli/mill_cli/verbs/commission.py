"""`millctl commission`: identify the axes, synthesise controllers, run the benchmark."""

from __future__ import annotations

import argparse

from mill_cli.verbs._args import parse_axes
from mill_common.console import emit_json

ORDER = 80


def register(sub: argparse._SubParsersAction) -> None:
    from mill_cli import commission

    s = sub.add_parser(
        "commission", help="identify the axes, synthesise controllers, run the benchmark",
        description=(commission.__doc__ or "").split("\n\n")[1].replace("\n", " "))
    s.add_argument("--axes", default="xyz", help="axes to identify (default xyz)")
    s.add_argument("--mode", default="offline", choices=("offline", "graph", "composed"),
                   help="how the experiments and the benchmark run (default offline)")
    s.add_argument("--weights", default="thesis_weights", help="weights for the synthesis")
    s.add_argument("--scenario", default="thesis_hinf",
                   help="benchmark scenario run with both controller sets")
    s.add_argument("--out", default=None, help="output directory (default bags/commission)")
    s.add_argument("--domain-id", type=int, default=None)
    s.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    s.set_defaults(func=cmd_commission)


def cmd_commission(args: argparse.Namespace) -> int:
    from mill_cli.commission import commission
    from mill_common.console import log
    from mill_sim.faults import report_faults
    from mill_sim.report import emit

    summary = commission(parse_axes(args.axes), args.mode, args.weights, args.scenario,
                         args.out, args.domain_id)
    if args.json:
        emit_json(summary)
    else:
        for a, d in summary["identification"].items():
            print(f"axis {a}: fit id {d['fit_id_percent']:.2f} % / val "
                  f"{d['fit_val_percent']:.2f} % (time), id {d['fit_id_freq_percent']:.2f} % /"
                  f" val {d['fit_val_freq_percent']:.2f} % (frequency)")
        emit(summary["runs"], False)
    return report_faults(summary["runs"], log)
