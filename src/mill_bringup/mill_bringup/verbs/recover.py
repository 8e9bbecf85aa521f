"""`millctl recover BAGDIR`: make a killed recorder's bag readable."""

from __future__ import annotations

import argparse
from pathlib import Path

from mill_bringup.console import emit_json

ORDER = 50


def register(sub: argparse._SubParsersAction) -> None:
    rc = sub.add_parser("recover", help="make a killed recorder's bag readable",
                        description="Rebuild a rosbag2 MCAP directory whose recorder was "
                        "killed (no metadata.yaml, no MCAP summary) from its complete chunks; "
                        "the recorder flushes every 0.5 s, so at most that is lost.")
    rc.add_argument("bag", metavar="BAGDIR")
    rc.add_argument("--json", action="store_true")
    rc.set_defaults(func=cmd_recover)


def cmd_recover(args: argparse.Namespace) -> int:
    from mill_bringup.recording import recover

    res = recover(Path(args.bag))
    doc = {"bag": str(res.path), "counts": res.counts, "duration_s": res.duration_s,
           "stop_reason": res.stop_reason, "discarded_bytes": res.discarded_bytes,
           "broken_file": str(res.broken_path)}
    if args.json:
        emit_json(doc)
    else:
        n = sum(res.counts.values())
        print(f"recovered {n} messages on {len(res.counts)} topics, {res.duration_s:.3f} s "
              f"of log time, into {res.path} (scan stopped: {res.stop_reason}; original kept "
              f"as {res.broken_path.name})")
    return 0
