"""`millctl report BAGDIR...`: error figures and report pages of recorded bags."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from mill_common.console import UserError, log

ORDER = 30


def register(sub: argparse._SubParsersAction) -> None:
    rep = sub.add_parser("report", help="error figures and plots of bags",
                         description="RMS and max errors (um), saturation (%%) and a report "
                         "page per bag (BAGDIR/plots/<scenario>.png and .svg) of offline or "
                         "graph bags; --compare: one page of the bags together.")
    rep.add_argument("bags", nargs="+", metavar="BAGDIR")
    rep.add_argument("--json", action="store_true", help="print JSON on stdout only")
    rep.add_argument("--no-plots", action="store_true", help="no page per bag")
    rep.add_argument("--compare", action="store_true",
                     help="also a comparison page of the bags (errors and spectra overlaid, "
                     "the RMS figures as a table): compare.png and .svg in the bags' common "
                     "parent directory, or --compare-out")
    rep.add_argument("--compare-out", metavar="FILE.png", default=None,
                     help="where --compare writes its PNG (the SVG beside it)")
    rep.set_defaults(func=cmd_report)


def _compare_png(args: argparse.Namespace, bags: list[Path]) -> Path | None:
    """The comparison page's PNG path (None without --compare), checked before any work."""
    if args.compare_out is not None and not args.compare:
        raise UserError("--compare-out needs --compare")
    if not args.compare:
        return None
    if len(bags) < 2:
        raise UserError("--compare needs two or more bags")
    if args.compare_out is not None:
        out = Path(args.compare_out)
        if out.suffix.lower() != ".png":
            raise UserError(f"--compare-out: expected a .png file name, got {out}")
    else:
        out = Path(os.path.commonpath([b.resolve().parent for b in bags])) / "compare.png"
    if out.is_dir():
        raise UserError(f"--compare-out: {out} is a directory")
    if not out.parent.is_dir():
        raise UserError(f"--compare-out: no directory {out.parent}")
    return out


def cmd_report(args: argparse.Namespace) -> int:
    from mill_sim.report import emit, metrics_of_bag, plot_compare, plot_run

    bags = [Path(b) for b in args.bags]
    for bag in bags:
        if not (bag / "metadata.yaml").is_file():
            raise UserError(f"not a rosbag2 directory (no metadata.yaml): {bag}")
    compare = _compare_png(args, bags)
    results, runs = [], []
    for bag in bags:
        run, m = metrics_of_bag(bag)
        if not args.no_plots:
            png = plot_run(run, m, bag / "plots" / f"{m['scenario']}.png")
            log(f"plot: {png} (and {png.with_suffix('.svg').name})")
        results.append(m)
        if compare is not None:
            runs.append((run, m))
    if compare is not None:
        png = plot_compare(runs, compare)[0]
        log(f"comparison: {png} (and {png.with_suffix('.svg').name})")
    emit(results, args.json)
    return 0
