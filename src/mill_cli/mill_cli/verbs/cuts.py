"""`millctl cuts`: the four chapter 4 cuts and the table beside the source's measurements."""

from __future__ import annotations

import argparse

ORDER = 25


def register(sub: argparse._SubParsersAction) -> None:
    from mill_cli.runs import MODES

    t = sub.add_parser("cuts", help="run the four chapter 4 cuts and print the part table",
                       description="Run cut_circle_ccpid, cut_circle_hinf, cut_square_ccpid "
                       "and cut_square_hinf (parts/circle_5mm.ngc and square_5mm.ngc at "
                       "4 mm/min, with the cutting load; about 4 minutes of machine time each) "
                       "into bags/ and print the part figures beside the source's.")
    t.add_argument("--mode", default="offline", choices=MODES,
                   help="offline (default: the cuts are long), graph or composed")
    t.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID for the nodes")
    t.add_argument("--bags", help="parent directory for the bags (default ./bags, replaced)")
    t.add_argument("--feed-override", type=float, default=None, metavar="PERCENT",
                   help="scale the programs' feeds (LinuxCNC's feed override, clipped to the "
                   "feed limit): a quicker, different cut")
    t.add_argument("--json", action="store_true")
    t.add_argument("--no-plots", action="store_true")
    t.set_defaults(func=cmd_cuts)


def cmd_cuts(args: argparse.Namespace) -> int:
    from mill_cli.runs import run_cuts
    from mill_common.console import UserError, emit_json, log
    from mill_sim.faults import report_faults
    from mill_sim.part_table import format_cuts

    if args.feed_override is not None and not args.feed_override > 0:
        raise UserError(f"--feed-override: must be > 0, got {args.feed_override:g}")
    results = run_cuts(args.mode, args.bags, plots=not args.no_plots,
                       domain_id=args.domain_id, feed_override_percent=args.feed_override)
    if args.json:
        emit_json(results)
    else:
        print(format_cuts(results))
    return report_faults(results, log)
