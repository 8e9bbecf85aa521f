"""millctl: the user's entry point (run scenarios, report on bags, synthesise controllers).

Progress and logs go to stderr; with --json, stdout holds only the JSON document. Bad input
gives one `millctl: error: ...` line and exit status 2; nothing partial is left behind.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

THESIS_SCENARIOS = ("thesis_ccpid", "thesis_ccpid_disturbed", "thesis_hinf",
                    "thesis_hinf_disturbed")
MODES = ("graph", "composed", "offline")


class UserError(Exception):
    """An error caused by the user's input: reported as one line, exit status 2."""


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


class Progress:
    """A one-line progress indicator on stderr (only when stderr is a terminal or forced)."""

    def __init__(self, label: str) -> None:
        self.label = label
        self.tty = sys.stderr.isatty()
        self._last = -1

    def __call__(self, k: int, n: int) -> None:
        pct = int(100 * k / max(n, 1))
        if pct // 10 == self._last // 10 and pct != 100:
            return
        self._last = pct
        end = "\r" if self.tty and pct < 100 else "\n"
        if self.tty or pct in (0, 100) or pct % 25 == 0:
            print(f"{self.label}: {pct:3d}% ({k}/{n} ticks)", end=end, file=sys.stderr,
                  flush=True)


def emit(results: Any, as_json: bool) -> None:
    """Results on stdout: the JSON document alone, or the table beside the source's."""
    from mill_bringup.report import finite_or_none, format_table

    if as_json:
        print(json.dumps(finite_or_none(results), indent=2))
    else:
        print(format_table(results if isinstance(results, list) else [results]))


# -- run -----------------------------------------------------------------------------------
def _default_out(scenario: str) -> Path:
    name = Path(scenario).stem if scenario.endswith((".yaml", ".yml")) else scenario
    return Path.cwd() / "bags" / name


def run_scenario(scenario: str, mode: str, out: str | None, plots: bool = True,
                 realtime: bool = False, plant: str = "plant_sim",
                 domain_id: int | None = None) -> dict[str, Any]:
    """Run one scenario into its bag directory; return its summary."""
    from mill_bringup.gating import gate_scenario
    from mill_bringup.metrics import run_metrics
    from mill_bringup.output import staged_output
    from mill_bringup.report import finite_or_none, plot_run
    from mill_bringup.scenario import load_scenario

    scn = load_scenario(scenario)
    final = Path(out) if out else _default_out(scenario)
    if out and final.exists():
        raise UserError(f"output directory exists, refusing to overwrite: {final}")
    if mode == "offline" and (realtime or plant != "plant_sim"):
        raise UserError("--realtime and --plant need --mode graph or composed")
    gate = gate_scenario(scn)
    for w in gate.warnings:
        log(f"gate warning: {w}")
    log(f"{scn.name}: {scn.n_ticks} ticks at {scn.rate_hz:g} Hz, "
        f"{scn.controller.kind} controller, mode {mode}"
        + (", real time" if realtime else "") + (f", {plant}" if mode != "offline" else ""))
    with staged_output(final, explicit=out is not None) as work:
        t0 = time.perf_counter()
        extra: dict[str, Any] = {}
        if mode == "offline":
            logged = simulate_offline(scn)
            extra["loop_elapsed_s"] = logged.elapsed_s
            extra["ticks_per_s"] = scn.n_ticks / logged.elapsed_s if logged.elapsed_s else None
            t1 = time.perf_counter()
            from mill_bringup.offline import write_bag

            write_bag(work, logged)
            extra["bag_write_s"] = time.perf_counter() - t1
            run = logged.to_run_data()
        else:
            from mill_bringup.bagio import read_run
            from mill_bringup.graph import run_graph

            extra["plant"] = run_graph(scn, work, mode, realtime, plant, domain_id)
            elapsed = time.perf_counter() - t0
            extra["elapsed_s"] = elapsed
            extra["ticks_per_s"] = scn.n_ticks / elapsed
            run = read_run(work)
        summary = run_metrics(run, scn.path)
        summary.update({
            "scenario": scn.name, "mode": mode, "realtime": realtime, "rate_hz": scn.rate_hz,
            "duration_s": scn.n_ticks / scn.rate_hz, "controller": scn.controller.kind,
            **extra, "gate": gate.summary_dict(),
        })
        (work / "summary.json").write_text(json.dumps(finite_or_none(summary), indent=2) + "\n")
        if plots:
            plot_run(run, summary, work / "plots" / f"{scn.name}.png")
    summary["bag"] = str(final)
    log(f"{scn.name}: bag written to {final}")
    return summary


def simulate_offline(scn):
    from mill_bringup.offline import simulate

    return simulate(scn, Progress(scn.name))


def cmd_run(args: argparse.Namespace) -> int:

    summary = run_scenario(args.scenario, args.mode, args.out, plots=not args.no_plots,
                           realtime=args.realtime, plant=args.plant, domain_id=args.domain_id)
    emit(summary, args.json)
    return 0


def cmd_thesis(args: argparse.Namespace) -> int:

    results = []
    for name in THESIS_SCENARIOS:
        out = str(Path(args.bags) / name) if args.bags else None
        if out and Path(out).exists():
            raise UserError(f"output directory exists, refusing to overwrite: {out}")
        results.append(run_scenario(name, args.mode, out, plots=not args.no_plots,
                                    domain_id=args.domain_id))
    emit(results, args.json)
    return 0


# -- report --------------------------------------------------------------------------------
def cmd_report(args: argparse.Namespace) -> int:
    from mill_bringup.report import metrics_of_bag, plot_run

    results = []
    for b in args.bags:
        bag = Path(b)
        if not (bag / "metadata.yaml").is_file():
            raise UserError(f"not a rosbag2 directory (no metadata.yaml): {bag}")
        run, m = metrics_of_bag(bag)
        if not args.no_plots:
            png = plot_run(run, m, bag / "plots" / f"{m['scenario']}.png")
            log(f"plot: {png}")
        results.append(m)
    emit(results, args.json)
    return 0


# -- node, recover --------------------------------------------------------------------------
def cmd_node(args: argparse.Namespace) -> int:
    """Start one node the way `ros2 run PKG EXE` does: resolved through the ament index."""
    from mill_bringup.graph import executable_path, ros_env

    exe = executable_path(args.package, args.executable)
    argv = [str(exe), *args.node_args]
    sys.stdout.flush()
    os.execve(str(exe), argv, ros_env())
    return 0  # not reached


def cmd_recover(args: argparse.Namespace) -> int:
    from mill_bringup.recording import recover
    from mill_bringup.report import finite_or_none

    bag = Path(args.bag)
    res = recover(bag)
    doc = {"bag": str(res.path), "counts": res.counts, "duration_s": res.duration_s,
           "stop_reason": res.stop_reason, "discarded_bytes": res.discarded_bytes,
           "broken_file": str(res.broken_path)}
    if args.json:
        print(json.dumps(finite_or_none(doc), indent=2))
    else:
        n = sum(res.counts.values())
        print(f"recovered {n} messages on {len(res.counts)} topics, {res.duration_s:.3f} s "
              f"of log time, into {res.path} (scan stopped: {res.stop_reason}; original kept "
              f"as {res.broken_path.name})")
    return 0


# -- parser --------------------------------------------------------------------------------
class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="millctl", description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    r = sub.add_parser("run", help="run a scenario into a rosbag2 directory",
                       description="Run SCENARIO (a shipped name or a YAML path) and write "
                       "bags/<name>/ (metadata.yaml, the .mcap file, summary.json, plots/).")
    r.add_argument("scenario", help="shipped scenario name or YAML file")
    r.add_argument("--mode", required=True, choices=MODES,
                   help="graph: one process per node (the default way to run); composed: "
                   "all nodes in one process; offline: the cores in one loop, no ROS")
    r.add_argument("--realtime", action="store_true",
                   help="sample on a wall timer at the control rate (graph/composed)")
    r.add_argument("--plant", default="plant_sim", choices=("plant_sim", "axis_driver"),
                   help="machine-side node: the simulator, or the lifecycle driver on its "
                   "simulator backend")
    r.add_argument("--domain-id", type=int, default=None,
                   help="ROS_DOMAIN_ID for the nodes (default: the environment's)")
    r.add_argument("--out", help="output bag directory (must not exist)")
    r.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    r.add_argument("--no-plots", action="store_true", help="do not write PNG plots")
    r.set_defaults(func=cmd_run)

    t = sub.add_parser("thesis", help="run the four source scenarios and print the table",
                       description="Run thesis_ccpid, thesis_ccpid_disturbed, thesis_hinf and "
                       "thesis_hinf_disturbed into bags/ and print their RMS errors beside the "
                       "source's.")
    t.add_argument("--mode", required=True, choices=MODES)
    t.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID for the nodes")
    t.add_argument("--bags", help="parent directory for the bags (default ./bags, replaced)")
    t.add_argument("--json", action="store_true")
    t.add_argument("--no-plots", action="store_true")
    t.set_defaults(func=cmd_thesis)

    rep = sub.add_parser("report", help="error figures and plots of bags",
                         description="RMS and max errors (um), saturation (%%) and PNG plots "
                         "(BAGDIR/plots/) of offline or graph bags.")
    rep.add_argument("bags", nargs="+", metavar="BAGDIR")
    rep.add_argument("--json", action="store_true", help="print JSON on stdout only")
    rep.add_argument("--no-plots", action="store_true")
    rep.set_defaults(func=cmd_report)

    nd = sub.add_parser("node", help="start one node as `ros2 run PKG EXE` would",
                        description="Resolve <prefix>/lib/PKG/EXE through the ament index "
                        "(as ros2run does) and run it with the remaining arguments, e.g. "
                        "`millctl node mill_control hinf_axis --ros-args -p axis:=y`.")
    nd.add_argument("package")
    nd.add_argument("executable")
    nd.add_argument("node_args", nargs=argparse.REMAINDER,
                    help="arguments for the node, e.g. --ros-args -p axis:=x")
    nd.set_defaults(func=cmd_node)

    rc = sub.add_parser("recover", help="make a killed recorder's bag readable",
                        description="Rebuild a rosbag2 MCAP directory whose recorder was "
                        "killed (no metadata.yaml, no MCAP summary) from its complete chunks; "
                        "the recorder flushes every 0.5 s, so at most that is lost.")
    rc.add_argument("bag", metavar="BAGDIR")
    rc.add_argument("--json", action="store_true")
    rc.set_defaults(func=cmd_recover)

    from mill_bringup.commission import add_commission_parser
    from mill_bringup.ident_cli import add_ident_parser
    from mill_bringup.synth_cli import add_synth_parser

    add_synth_parser(sub)
    add_ident_parser(sub)
    add_commission_parser(sub)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    args = build_parser().parse_args(argv)
    from mill_bringup.graph import GraphError
    from mill_common.config import ConfigError

    try:
        return int(args.func(args) or 0)
    except (UserError, ConfigError, FileExistsError, FileNotFoundError, GraphError) as exc:
        print(f"millctl: error: {exc}", file=sys.stderr)
        return 2
    except ValueError as exc:
        print(f"millctl: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("millctl: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
