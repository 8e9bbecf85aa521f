"""`millctl params SCENARIO --out FILE`: the graph's parameters file, for hand-started nodes."""

from __future__ import annotations

import argparse
import shlex
import shutil
import sys
from pathlib import Path

from mill_common.console import UserError, log, shown

ORDER = 45


def register(sub: argparse._SubParsersAction) -> None:
    pp = sub.add_parser("params", help="write the node graph's parameters file of a scenario",
                        description="Write the --params-file that `millctl run` would give the "
                        "nodes of SCENARIO (a section per node name), so the nodes can be "
                        "started by hand, e.g. on two hosts: `millctl node PKG EXE --ros-args "
                        "-r __node:=NAME --params-file FILE`. Prints the node list.")
    pp.add_argument("scenario", help="shipped scenario name or YAML file")
    pp.add_argument("--out", required=True, help="parameters file to write (must not exist)")
    pp.add_argument("--bag", default=None,
                    help="bag directory the recorder writes (default: bags/<name>)")
    pp.add_argument("--realtime", action="store_true", help="sample on a wall timer")
    pp.add_argument("--plant", default="plant_sim", choices=("plant_sim", "axis_driver"))
    pp.add_argument("--backend", default="sim", choices=("sim", "udp"),
                    help="the axis_driver's backend (with --plant axis_driver)")
    pp.set_defaults(func=cmd_params)


def millctl_command() -> str:
    """How to call this millctl in a printed command: `millctl` when that name finds this
    very program on PATH, else its absolute path (so each printed line runs as printed)."""
    here = Path(sys.argv[0]).resolve() if sys.argv and sys.argv[0] else None
    if here is None or here.name != "millctl":
        return "millctl"
    found = shutil.which("millctl")
    return "millctl" if found and Path(found).resolve() == here else shlex.quote(str(here))


def cmd_params(args: argparse.Namespace) -> int:
    from mill_bag.output import check_writable_file, default_output, write_new_text
    from mill_graph.graph import params_text, plan
    from mill_sim.scenario import load_scenario
    from mill_sim.scenario_gate import gate_scenario

    # a name the file system holds, not a link, under directories, writable; then new
    out = check_writable_file(Path(args.out))
    if out.exists():
        raise UserError(f"parameters file exists, refusing to overwrite: {shown(args.out)}")
    scn = load_scenario(args.scenario)
    gate_scenario(scn)
    bag = Path(args.bag).resolve() if args.bag else default_output(args.scenario)
    stats = bag.parent / f"{bag.name}_plant_stats.json"
    if args.backend != "sim" and args.plant != "axis_driver":
        raise UserError("--backend needs --plant axis_driver")
    nodes = plan(scn, bag, args.realtime, args.plant, stats, backend=args.backend)
    write_new_text(out, params_text(nodes))  # O_EXCL: never through a link
    log(f"{scn.name}: parameters of {len(nodes)} nodes written to {shown(out)} (bag: "
        f"{shown(bag)}, plant figures: {shown(stats)})")
    exe, params_file = millctl_command(), shlex.quote(str(out.resolve()))
    for n in nodes:
        print(f"{exe} node {n.package} {n.executable} --ros-args -r __node:={n.name} "
              f"--params-file {params_file}")
    return 0
