"""`millctl recover BAGDIR`: make a killed recorder's bag readable."""

from __future__ import annotations

import argparse
from pathlib import Path

from mill_common.console import emit_json

ORDER = 50


def register(sub: argparse._SubParsersAction) -> None:
    rc = sub.add_parser("recover", help="make a killed run's bag readable",
                        description="Rebuild a rosbag2 MCAP directory whose recorder was "
                        "killed (no metadata.yaml, no MCAP summary) from its complete chunks "
                        "(the recorder flushes every 0.5 s, so at most that is lost); or, for "
                        "a run's destination, the staged run a killed millctl left beside it "
                        "(.NAME.tmp-*), moved into place.")
    rc.add_argument("bag", metavar="BAGDIR", nargs="?",
                    help="the bag directory or the run's destination; with --list: the "
                    "directory to look in (default ./bags)")
    rc.add_argument("--list", action="store_true",
                    help="list the staging directories killed runs left")
    rc.add_argument("--json", action="store_true")
    rc.set_defaults(func=cmd_recover)


def cmd_recover(args: argparse.Namespace) -> int:
    from mill_bag.recovery import list_stale, recover_destination, recovered_document
    from mill_common.console import UserError

    if args.list:
        return list_stale(Path(args.bag or "bags"), args.json)
    if not args.bag:
        raise UserError("recover: give BAGDIR (or --list)")
    doc = recovered_document(recover_destination(args.bag))
    if args.json:
        emit_json(doc)
    else:
        print(doc["message"])
    return 0
