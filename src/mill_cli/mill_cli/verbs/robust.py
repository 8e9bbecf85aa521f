"""`millctl robust SCENARIO --samples N --spread F [--seed S] [--json]`: Monte Carlo over
the plant (stable fraction and RMS percentiles)."""

from __future__ import annotations

import argparse

ORDER = 25


def register(sub: argparse._SubParsersAction) -> None:
    r = sub.add_parser("robust", help="Monte Carlo over plant variations of a scenario",
                       description="Scale each plant gain and pole by independent uniform "
                       "factors in [1-F, 1+F], gate and simulate every sample offline with the "
                       "nominal controllers; print the stable fraction and the RMS errors' "
                       "p50, p95 and max (um) over the stable samples; a sample the safety "
                       "supervisor trips is not stable: its fault is reported and counted "
                       "(exit status 3 when every sample trips).")
    r.add_argument("scenario", metavar="SCENARIO")
    r.add_argument("--samples", type=int, required=True, help="number of plant variations")
    r.add_argument("--spread", type=float, required=True, help="F: factors in [1-F, 1+F]")
    r.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    r.add_argument("--json", action="store_true", help="print JSON on stdout only")
    r.set_defaults(func=cmd_robust)


def cmd_robust(args: argparse.Namespace) -> int:
    """Exit status 3 (a fault) when the safety supervisor tripped every sample."""
    from mill_common.console import emit_json, log
    from mill_sim.faults import EXIT_FAULT
    from mill_sim.robust import all_tripped, format_robust, run_robust

    doc = run_robust(args.scenario, args.samples, args.spread, args.seed)
    if args.json:
        emit_json(doc)
    else:
        print(format_robust(doc))
    if not all_tripped(doc):
        return 0
    codes = ", ".join(f"{k}: {n}" for k, n in doc["faults"].items())
    log(f"millctl: fault: robust {doc['scenario']}: every one of the {doc['samples']} samples "
        f"tripped ({codes}); no RMS figures")
    return EXIT_FAULT
