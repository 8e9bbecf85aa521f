"""Lockstep speed of the full node graph: ticks per second, against a bare rclpy baseline.

The project's graph (trajectory, plant_sim, three axis controllers, contour_error, recorder)
runs a scenario in lockstep in `graph` mode (one process per node, each resolved through the
ament index as `millctl run --mode graph` starts them) and in `composed` mode (all nodes in one
process on one EventsExecutor, `mill_graph.graph.run_composed`). Beside each, in the same
run, `benchmarks/bare_graph.py` runs the same topology in bare rclpy (same node count and
process layout, EventsExecutor, TICK_QOS / KEEP_ALL RECORDER_QOS, the same message types,
trivial laws, a counting subscriber for the recorder, the same lockstep rule), twice: with
raw input subscriptions decoded by the fixed layouts, as the project's nodes read theirs
(`--raw`: the baseline of the ratio), and with typed subscriptions (printed beside it).

Both sides are timed the same way, at the plant, excluding start-up: from the first sample
(tick 0, once the graph is connected) to the arrival of the last tick's commands, over the
same number of ticks. The project's plant gets that stopwatch from `project_run.py` (a wrapper
of its `_sample`, one monotonic clock read per tick). Each figure is the best of --repeat
runs; project and baseline alternate. The project runs in ROS domain --domain-ids[0], the
baseline in [1], with localhost-only discovery (`mill_graph.graph.ros_env`).

    .venv/bin/python benchmarks/graph_ticks.py [--scenario thesis_hinf] [--ticks N]
        [--repeat 2] [--modes graph,composed,manager] [--domain-ids 231,232]

In `manager` mode (`millctl run --mode manager`: the manager node, which records the bag in
its own process) the baseline is `bare_graph.py manager`: the same publishers publishing
fixed payloads back to back, nothing recorded; the manager's CPU time per tick is printed
too (process time over the ticks, its DDS threads included).
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

from benchlib import (
    GraphError,
    bare,
    log,
    project_composed,
    project_graph,
    project_manager,
    short_scenario,
)

from mill_sim.scenario import load_scenario


def main() -> int:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n")[0],
        epilog="Progress goes to stderr, the table to stdout. Aim: ratio >= 0.8.")
    ap.add_argument("--scenario", default="thesis_hinf",
                    help="shipped scenario name or YAML file (default thesis_hinf)")
    ap.add_argument("--ticks", type=int, default=None,
                    help="cut the scenario to N ticks (a copy with duration_s)")
    ap.add_argument("--repeat", type=int, default=2, help="runs of each; best is kept")
    ap.add_argument("--modes", default="graph,composed",
                    help="comma-separated: graph, composed, manager (default graph,composed)")
    ap.add_argument("--domain-ids", default="231,232",
                    help="ROS_DOMAIN_ID of the project's runs and of the baseline's")
    ap.add_argument("--keep", action="store_true", help="keep the work directory (logs, bags)")
    args = ap.parse_args()
    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    if not modes or any(m not in ("graph", "composed", "manager") for m in modes):
        ap.error("--modes takes graph, composed and/or manager")
    try:
        dom_project, dom_bare = (int(x) for x in args.domain_ids.split(","))
    except ValueError:
        ap.error("--domain-ids takes two integers, e.g. 231,232")
    if args.ticks is not None and args.ticks < 10:
        ap.error("--ticks must be >= 10")

    tmp = Path(tempfile.mkdtemp(prefix="graph_ticks."))
    try:
        scn_arg = short_scenario(args.scenario, args.ticks, tmp) if args.ticks else args.scenario
        scn = load_scenario(scn_arg)
        n = scn.n_ticks
        timeout_s = 120.0 + n / 50.0  # a safety net only: shared machines get slow
        log(f"{scn.name}: {n} ticks, modes {', '.join(modes)}, best of {args.repeat} "
            f"(domains {dom_project}/{dom_bare}, work dir {tmp})")
        best: dict[tuple[str, str], dict] = {}
        for i in range(args.repeat):
            for mode in modes:
                sides = ("project", "baseline") if mode == "manager" else (
                    "project", "baseline", "typed")
                for side in sides:
                    work = tmp / f"{mode}-{side}-{i}"
                    work.mkdir()
                    t_start = time.monotonic()
                    if side != "project":
                        r = bare(mode, n, work, dom_bare, timeout_s, raw=side == "baseline")
                    elif mode == "graph":
                        r = project_graph(scn_arg, work, dom_project, timeout_s)
                    elif mode == "manager":
                        r = project_manager(scn_arg, work, dom_project, timeout_s)
                    else:
                        r = project_composed(scn_arg, work, dom_project, timeout_s)
                    if r["ticks"] != n:
                        raise GraphError(f"{side} {mode}: {r['ticks']} ticks, expected {n}")
                    log(f"  run {i + 1}/{args.repeat} {mode:<8} {side:<8} "
                        f"{r['ticks_per_s']:8,.0f} ticks/s "
                        f"({time.monotonic() - t_start:.1f} s with start-up)")
                    key = (mode, side)
                    if key not in best or r["ticks_per_s"] > best[key]["ticks_per_s"]:
                        best[key] = r
    except GraphError as exc:
        log(f"graph_ticks: error: {exc} (work dir kept: {tmp})")
        return 1
    if not args.keep:
        shutil.rmtree(tmp, ignore_errors=True)

    print(f"scenario {scn.name}: {n} lockstep ticks, ticks/s from the first sample to the "
          f"last command (best of {args.repeat})")
    print("baseline: bare rclpy, raw inputs (graph, composed) / bare publisher (manager); "
          "typed: bare rclpy, typed inputs")
    print(f"{'mode':<10} {'project':>12} {'baseline':>12} {'ratio':>7} {'typed':>10} "
          f"{'ratio':>7}   {'project incl. start-up':>22}")
    for mode in modes:
        p, b = best[(mode, "project")], best[(mode, "baseline")]
        typed = best.get((mode, "typed"))
        t_cols = (f"{typed['ticks_per_s']:>10,.0f} {p['ticks_per_s'] / typed['ticks_per_s']:>7.2f}"
                  if typed else f"{'-':>10} {'-':>7}")
        layout = {"graph": "7 processes", "composed": "1 process, 7 nodes",
                  "manager": "1 process, recording itself"}[mode]
        cpu = ""
        if mode == "manager":
            cpu = (f"; CPU per tick {p['cpu_s_per_tick'] * 1e3:.3f} ms (bare "
                   f"{b.get('cpu_s_per_tick', float('nan')) * 1e3:.3f} ms)")
        print(f"{mode:<10} {p['ticks_per_s']:>12,.0f} {b['ticks_per_s']:>12,.0f} "
              f"{p['ticks_per_s'] / b['ticks_per_s']:>7.2f} {t_cols}   "
              f"{p['wall_ticks_per_s']:>22,.0f}   ({layout}{cpu})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
