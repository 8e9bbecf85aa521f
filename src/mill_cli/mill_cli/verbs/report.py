"""`millctl report BAGDIR...`: error figures and plots of recorded bags."""

from __future__ import annotations

import argparse
from pathlib import Path

from mill_common.console import UserError, log

ORDER = 30


def register(sub: argparse._SubParsersAction) -> None:
    rep = sub.add_parser("report", help="error figures and plots of bags",
                         description="RMS and max errors (um), saturation (%%) and PNG plots "
                         "(BAGDIR/plots/) of offline or graph bags.")
    rep.add_argument("bags", nargs="+", metavar="BAGDIR")
    rep.add_argument("--json", action="store_true", help="print JSON on stdout only")
    rep.add_argument("--no-plots", action="store_true")
    rep.set_defaults(func=cmd_report)


def cmd_report(args: argparse.Namespace) -> int:
    from mill_sim.report import emit, metrics_of_bag, plot_run

    results = []
    for b in args.bags:
        bag = Path(b)
        if not (bag / "metadata.yaml").is_file():
            raise UserError(f"not a rosbag2 directory (no metadata.yaml): {bag}")
        run, m = metrics_of_bag(bag)
        if not args.no_plots:
            png = plot_run(run, m, bag / "plots" / f"{m['scenario']}.png")
            log(f"plot: {png}")
        results.append(m)
    emit(results, args.json)
    return 0
