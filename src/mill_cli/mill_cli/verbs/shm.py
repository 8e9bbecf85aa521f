"""`millctl shm [--clean]`: Fast DDS shared-memory segments that ended processes left."""

from __future__ import annotations

import argparse
from pathlib import Path

from mill_common.console import UserError, emit_json

ORDER = 90


def register(sub: argparse._SubParsersAction) -> None:
    sh = sub.add_parser("shm", help="count (--clean: remove) the Fast DDS shared-memory "
                        "segments of ended processes",
                        description="A node killed without its DDS teardown (SIGKILL) leaves "
                        "its Fast DDS data segment in /dev/shm (about 0.5 MB and two files "
                        "each). This counts the segments in use and those whose owner process "
                        "is gone (its lock on the segment's `_el` file released); --clean "
                        "removes the latter. A live process's segment is never touched "
                        "(mill_ros.fastdds_shm).")
    sh.add_argument("--clean", action="store_true", help="remove the ended processes' segments")
    sh.add_argument("--dir", default=None, help="shared-memory directory (default /dev/shm)")
    sh.add_argument("--json", action="store_true", help="print JSON on stdout only")
    sh.set_defaults(func=cmd_shm)


def cmd_shm(args: argparse.Namespace) -> int:
    from mill_ros.fastdds_shm import SHM_DIR, clean_segments, scan_segments

    directory = Path(args.dir) if args.dir else SHM_DIR
    if not directory.is_dir():
        raise UserError(f"not a directory: {directory}")
    rep = clean_segments(directory) if args.clean else scan_segments(directory)
    if args.json:
        emit_json(rep.as_dict())
    else:
        print(rep.text())
    return 0
