"""`millctl floor SCENARIO [--machine FILE] [--disturbance YAML] [--run BAG] [--json]`: the
smallest contour error a bounded input reaches on the scenario's path under its tones."""

from __future__ import annotations

import argparse

ORDER = 27


def register(sub: argparse._SubParsersAction) -> None:
    s = sub.add_parser(
        "floor", help="the contour-error floor of a scenario under its sinusoidal disturbance",
        description="The smallest Ec (um) any controller can reach on the scenario's path "
        "with the machine's command limits, knowing the disturbance's sinusoids in advance: "
        "per axis the volts cancelling them would need, and where the command cannot afford "
        "them the bounded least-squares input (mill_sim.floor). Given in steady state and "
        "from rest (a run's start: the machine at rest, the tones at their phase of tick "
        "0). Noise, steps, ramps and the cutting load are no tones: listed as left out.")
    s.add_argument("scenario", metavar="SCENARIO", help="a shipped scenario name or a file")
    s.add_argument("--machine", default=None, metavar="FILE",
                   help="a machine-model file instead of the scenario's machine")
    s.add_argument("--disturbance", default=None, metavar="YAML",
                   help="a disturbance list (the scenario `disturbance:` syntax) instead of "
                        "the scenario's")
    s.add_argument("--run", default=None, metavar="BAG",
                   help="a recorded run of the scenario: its Ec beside the floor")
    s.add_argument("--json", action="store_true", help="print the results as JSON on stdout")
    s.set_defaults(func=cmd_floor)


def cmd_floor(args: argparse.Namespace) -> int:
    from mill_cli.floor import floor_document, format_floor
    from mill_common.console import emit_json

    doc = floor_document(args.scenario, args.machine, args.disturbance, args.run)
    if args.json:
        emit_json(doc)
    else:
        print(format_floor(doc))
    return 0
