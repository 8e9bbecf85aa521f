"""`millctl synth`: mixed-sensitivity H-infinity synthesis into a controller file."""

from __future__ import annotations

import argparse


def add_synth_parser(sub: argparse._SubParsersAction) -> None:
    s = sub.add_parser("synth", help="synthesise H-infinity controllers (mixed sensitivity)")
    s.set_defaults(func=lambda args: (_ for _ in ()).throw(NotImplementedError("synth")))
