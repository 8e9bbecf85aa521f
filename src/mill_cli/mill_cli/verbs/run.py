"""`millctl run SCENARIO --mode ...`: one scenario into a rosbag2 directory."""

from __future__ import annotations

import argparse

LIVE_PORT = 8765  # Foxglove's usual port (mill_live.server.DEFAULT_PORT)
ORDER = 10


def register(sub: argparse._SubParsersAction) -> None:
    from mill_cli.runs import MODES
    from mill_graph.rosenv import DISCOVERY_RANGES
    from mill_sim.budget import DEFAULT_MAX_TICKS

    r = sub.add_parser("run", help="run a scenario into a rosbag2 directory",
                       description="Run SCENARIO (a shipped name or a YAML path) and write "
                       "bags/<name>/ (metadata.yaml, the .mcap file, summary.json, plots/).")
    r.add_argument("scenario", help="shipped scenario name, YAML file, or a part program "
                   "PART.ngc (run with the program_default scenario)")
    r.add_argument("--mode", default="graph", choices=MODES,
                   help="graph (default): one process per node, the way to run; composed: "
                   "all nodes in one process; offline: the cores in one loop, no ROS; "
                   "manager: one node steps the whole loop and publishes every topic")
    r.add_argument("--realtime", action="store_true",
                   help="sample on a wall timer at the control rate (graph/composed/manager)")
    r.add_argument("--plant", default="plant_sim", choices=("plant_sim", "axis_driver"),
                   help="machine side: the simulator, or the lifecycle driver over its "
                   "--backend (the manager: its loop steps the same backend)")
    r.add_argument("--backend", default="sim", choices=("sim", "udp"),
                   help="axis_driver's backend: the simulator in-process, or (udp) a DAQ "
                   "reached over UDP: an emulator process on the loopback started for the "
                   "run, or the one at --address")
    r.add_argument("--address", default=None, metavar="HOST:PORT",
                   help="with --backend udp: drive the DAQ already running there (a real "
                   "machine, or a daq_emulator started by hand with its own model) instead "
                   "of starting an emulator for the run")
    r.add_argument("--namespace", default="",
                   help="ROS namespace of every node, e.g. /m1 (topics are relative: /m1/"
                   "mill/setpoint ...; the bag keeps the contract's names)")
    r.add_argument("--domain-id", type=int, default=None,
                   help="ROS_DOMAIN_ID for the nodes (default: the environment's)")
    r.add_argument("--discovery", default="LOCALHOST", choices=DISCOVERY_RANGES,
                   help="ROS_AUTOMATIC_DISCOVERY_RANGE of the nodes (default LOCALHOST: a run "
                   "stays on this host; ROS_STATIC_PEERS is passed on as set)")
    r.add_argument("--out", help="output bag directory (must not exist)")
    r.add_argument("--max-ticks", type=int, default=DEFAULT_MAX_TICKS,
                   help="refuse a run of more ticks than this (default %(default)s)")
    r.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    r.add_argument("--no-plots", action="store_true", help="do not write PNG plots")
    r.add_argument("--live", nargs="?", type=int, const=LIVE_PORT, default=None,
                   metavar="PORT",
                   help="serve the run live to Foxglove over its WebSocket protocol on "
                   f"127.0.0.1:PORT (default {LIVE_PORT}; 0: a free port, logged): the "
                   "live node beside the run (graph, composed, manager)")
    r.add_argument("--allow-long-dwell", action="store_true",
                   help="accept a part program's G4 P above 60 s (P is seconds, as in "
                   "LinuxCNC; a Fanuc P is milliseconds)")
    r.set_defaults(func=cmd_run)


def cmd_run(args: argparse.Namespace) -> int:
    from mill_cli.runs import run_scenario
    from mill_common.console import log
    from mill_sim.faults import report_faults
    from mill_sim.report import emit

    summary = run_scenario(args.scenario, args.mode, args.out, plots=not args.no_plots,
                           realtime=args.realtime, plant=args.plant, domain_id=args.domain_id,
                           discovery=args.discovery, backend=args.backend,
                           namespace=args.namespace, max_ticks=args.max_ticks,
                           allow_long_dwell=args.allow_long_dwell, address=args.address,
                           live_port=args.live)
    emit(summary, args.json)
    return report_faults([summary], log)
