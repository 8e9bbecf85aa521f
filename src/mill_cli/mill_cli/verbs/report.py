"""`millctl report BAGDIR...`: error figures and report pages of recorded bags."""

from __future__ import annotations

import argparse
import contextlib
import os
from pathlib import Path

from mill_common.console import UserError, log, shown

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
    from mill_bag.output import OutputError, check_writable_file

    if args.compare_out is not None and not args.compare:
        raise UserError("--compare-out needs --compare")
    if not args.compare:
        return None
    if len(bags) < 2:
        raise UserError("--compare needs two or more bags")
    if args.compare_out is not None:
        out = Path(args.compare_out)
        if out.suffix.lower() != ".png":
            raise UserError(f"--compare-out: expected a .png file name, got {shown(out)}")
    else:
        out = Path(os.path.commonpath([b.resolve().parent for b in bags])) / "compare.png"
    if out.is_dir():
        raise UserError(f"--compare-out: {shown(out)} is a directory")
    if not out.parent.is_dir():
        raise UserError(f"--compare-out: no directory {shown(out.parent)}")
    try:
        for p in (out, out.with_suffix(".svg")):
            check_writable_file(p, "--compare-out")
    except OutputError as exc:
        raise UserError(str(exc)) from None
    return out


def cmd_report(args: argparse.Namespace) -> int:
    """Every bag is read and every page's place checked before the first page is written;
    a page that cannot be written removes the ones this call made (one error line)."""
    from mill_sim.report import emit, metrics_of_bag

    bags = [Path(b) for b in args.bags]
    for bag in bags:
        if not (bag / "metadata.yaml").is_file():
            raise UserError(f"not a rosbag2 directory (no metadata.yaml): {shown(bag)}")
    compare = _compare_png(args, bags)
    read = [metrics_of_bag(bag) for bag in bags]
    pngs = [] if args.no_plots else _plot_places(bags, read)
    _write_pages(pngs, read, compare)
    emit([m for _, m in read], args.json)
    return 0


def _plot_places(bags: list[Path], read: list) -> list[Path]:
    """Each bag's page, BAGDIR/plots/NAME.png and .svg, checked: plots/ not a symbolic link,
    the files not links nor directories, the place writable."""
    from mill_bag.output import OutputError, check_writable_file
    from mill_sim.report import plot_name

    pngs = []
    for bag, (_, m) in zip(bags, read):
        plots = bag / "plots"
        if plots.is_symlink():
            raise UserError(f"{shown(plots)} is a symbolic link: refusing to write through it "
                            "(remove it, or give --no-plots)")
        png = plots / plot_name(m["scenario"])
        try:
            for p in (png, png.with_suffix(".svg")):
                check_writable_file(p, "plot")
        except OutputError as exc:
            raise UserError(f"{exc} (give --no-plots to report without plots)") from None
        pngs.append(png)
    return pngs


def _write_pages(pngs: list[Path], read: list, compare: Path | None) -> None:
    """Each bag's page (PNG and SVG) and the comparison page; on an error none of what this
    call made is left (a page it replaced stays replaced)."""
    from mill_bag.output import writable_error
    from mill_sim.report import plot_compare, plot_run

    made: list[Path] = []
    said: list[str] = []  # logged once every page is written
    where = compare
    try:
        for png, (run, m) in zip(pngs, read):
            where = png
            made += [p for p in (png.parent, png, png.with_suffix(".svg")) if not p.exists()]
            plot_run(run, m, png)
            said.append(f"plot: {shown(png)} (and {shown(png.with_suffix('.svg').name)})")
        if compare is not None:
            where = compare
            made += [p for p in (compare, compare.with_suffix(".svg")) if not p.exists()]
            png = plot_compare(read, compare)[0]
            said.append(f"comparison: {shown(png)} (and "
                        f"{shown(png.with_suffix('.svg').name)})")
    except BaseException as exc:
        for p in reversed(made):
            with contextlib.suppress(OSError):
                if p.is_dir():
                    p.rmdir()
                else:
                    p.unlink()
        if isinstance(exc, OSError) and where is not None and (
                err := writable_error(exc, where)) is not None:
            raise err from None
        raise
    for line in said:
        log(line)
