"""`millctl thesis --mode ...`: the four source scenarios and the table beside the source's."""

from __future__ import annotations

import argparse

ORDER = 20


def register(sub: argparse._SubParsersAction) -> None:
    from mill_cli.runs import MODES

    t = sub.add_parser("thesis", help="run the source's benchmark (and the rows beyond it) and "
                       "print the table",
                       description="Run thesis_ccpid, thesis_ccpid_disturbed, thesis_hinf and "
                       "thesis_hinf_disturbed into bags/ and print their RMS errors beside the "
                       "source's, then the rows beyond the source (feedforward, tuned CC-PID, "
                       "cross-coupled H-infinity, contour_best; nominal and disturbed).")
    t.add_argument("--mode", required=True, choices=MODES,
                   help="graph: every node its own process; composed: all nodes in one "
                   "process; offline: the cores without ROS; manager: one node stepping the "
                   "whole loop (all write the same bags)")
    t.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID for the nodes")
    t.add_argument("--bags", help="parent directory for the bags (default ./bags, replaced)")
    t.add_argument("--json", action="store_true")
    t.add_argument("--no-plots", action="store_true")
    t.add_argument("--source-only", action="store_true",
                   help="only the source's four scenarios")
    t.set_defaults(func=cmd_thesis)


def cmd_thesis(args: argparse.Namespace) -> int:
    from mill_cli.runs import run_thesis
    from mill_common.console import log
    from mill_sim.faults import report_faults
    from mill_sim.report import emit

    results = run_thesis(args.mode, args.bags, plots=not args.no_plots,
                         domain_id=args.domain_id, beyond=not args.source_only)
    emit(results, args.json)
    return report_faults(results, log)
