"""Real time at 1 kHz: the project's graph against a bare Python sleep loop, same run.

The project's graph (one process per node, `plant_sim` sampling on its 1 kHz wall timer, as
`millctl run SCENARIO --mode graph --realtime` runs it; --mode composed: all in one process)
for --seconds of the scenario (a copy with `duration_s`). Its figures are the plant's run
figures, the `plant` section of `millctl run`'s summary.json: deadline misses per axis (a
tick whose command had not arrived by the next sample) and command latency p50/p99. The
plant's timer skips the slots it could not serve (a wake-up late by 50 ms fires once, not 50
times), which the plant does not count; a stopwatch on its samples (`project_run.py`) gives
the sampling time, so the skipped slots are counted here as well, and "missed or skipped" is
comparable with the baseline.

The baseline, run just before and just after the graph for the same number of slots: a bare
Python loop that sleeps to each 1 ms slot on a monotonic deadline and counts the slots it did
not wake up in (a late wake-up serves the slot it lands in and skips the ones it overslept).
This VM freezes for 5-90 ms several times a second, so even that misses several percent:
only the difference counts. `millctl run --realtime` runs the graph's processes (the manager:
its loop thread) SCHED_FIFO at priority 50 when the OS permits it (`mill_graph.rtsched`),
so the baseline runs twice each time, as is and with the same privileges (the same
`rtsched` call); the difference is taken against the baseline with the project's privileges.

    .venv/bin/python benchmarks/realtime_1khz.py [--seconds 5] [--mode graph|composed]
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

from benchlib import (
    GraphError,
    busy_process,
    log,
    project_composed,
    project_graph,
    project_manager,
    short_scenario,
)

from mill_common.contract import AXES
from mill_graph import rtsched
from mill_sim.scenario import load_scenario


def sleep_loop(n: int, rate_hz: float) -> dict:
    """Target n slots of 1/rate_hz s; count the slots not woken up in (and the longest
    time between two wake-ups, `worst_gap_s`)."""
    period = 1.0 / rate_hz
    mono, sleep = time.monotonic, time.sleep
    t0 = mono() + 0.01
    i = served = 0
    last = worst = 0.0
    while i < n:
        target = t0 + i * period
        now = mono()
        if now < target:
            sleep(target - now)
            now = mono()
        slot = int((now - t0) / period)  # the slot this wake-up lands in (>= i)
        if slot >= n:
            break
        if last and now - last > worst:
            worst = now - last
        last = now
        served += 1  # the slot it lands in; the ones it overslept (i..slot-1) are missed
        i = max(slot, i) + 1
    return {"slots": n, "missed": n - served, "missed_pct": 100.0 * (n - served) / n,
            "worst_gap_s": worst}


def baselines(n: int, rate_hz: float) -> tuple[dict, dict]:
    """The sleep loop as is, then with the privileges `millctl run --realtime` asks for."""
    plain = sleep_loop(n, rate_hz)
    with rtsched.priority_of_this_thread(rtsched.DEFAULT_PRIORITY) as used:
        rt = sleep_loop(n, rate_hz)
    rt["scheduler"] = used
    log(f"  baseline: {plain['missed_pct']:.2f}% of slots missed; {used}: "
        f"{rt['missed_pct']:.2f}%")
    return plain, rt


def main() -> int:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n")[0],
        epilog="Progress goes to stderr, the figures to stdout.")
    ap.add_argument("--seconds", type=float, default=5.0,
                    help="real-time seconds of the scenario (default 5)")
    ap.add_argument("--scenario", default="thesis_hinf",
                    help="shipped scenario name or YAML file (default thesis_hinf)")
    ap.add_argument("--mode", default="graph", choices=("graph", "composed", "manager"),
                    help="graph: one process per node (default); composed: one process; "
                    "manager: the manager node (and the recorder)")
    ap.add_argument("--load", action="store_true",
                    help="keep one core busy with one extra process during all of it "
                    "(baselines included)")
    ap.add_argument("--domain-id", type=int, default=231, help="ROS_DOMAIN_ID of the graph")
    ap.add_argument("--keep", action="store_true", help="keep the work directory (logs, bag)")
    args = ap.parse_args()
    if not 0.1 <= args.seconds <= 120:
        ap.error("--seconds must be in [0.1, 120]")

    tmp = Path(tempfile.mkdtemp(prefix="realtime_1khz."))
    load = None
    try:
        rate = load_scenario(args.scenario).rate_hz
        n = round(args.seconds * rate)
        scn_arg = short_scenario(args.scenario, n, tmp)
        scn = load_scenario(scn_arg)
        log(f"{scn.name}: {n} slots at {rate:g} Hz; baseline, {args.mode} (domain "
            f"{args.domain_id}), baseline (work dir {tmp})")
        load = busy_process() if args.load else None
        before, before_rt = baselines(n, rate)
        work = tmp / "graph"
        work.mkdir()
        t0 = time.monotonic()
        runner = {"graph": project_graph, "composed": project_composed,
                  "manager": project_manager}[args.mode]
        run = runner(scn_arg, work, args.domain_id, 120.0 + 5 * args.seconds, realtime=True)
        log(f"  {args.mode}: done in {time.monotonic() - t0:.1f} s with start-up")
        after, after_rt = baselines(n, rate)
        if load is not None:
            load.kill()
            load.wait()
    except (GraphError, ValueError) as exc:
        if load is not None:
            load.kill()
        log(f"realtime_1khz: error: {exc} (work dir kept: {tmp})")
        return 1
    if not args.keep:
        shutil.rmtree(tmp, ignore_errors=True)

    plant = run["plant"]
    if not plant:
        log("realtime_1khz: error: the plant wrote no run figures")
        return 1
    ticks = plant["ticks"]
    misses = plant["deadline_misses"]
    slots = max(ticks, round((run["last_s"] - run["first_s"]) * rate))
    skipped = slots - ticks
    miss_pct = {a: 100.0 * misses[a] / ticks for a in AXES}
    lost_pct = {a: 100.0 * (misses[a] + skipped) / slots for a in AXES}
    plain = (before["missed_pct"] + after["missed_pct"]) / 2
    with_rt = (before_rt["missed_pct"] + after_rt["missed_pct"]) / 2
    scheduler = plant.get("scheduler", "SCHED_OTHER")
    # the baseline with the project's privileges: FIFO if the project got FIFO
    base = with_rt if scheduler.startswith("SCHED_FIFO") else plain
    worst = max(AXES, key=lambda a: lost_pct[a])

    def axes(d: dict) -> str:
        return "  ".join(f"{a} {d[a]:6.2f}" for a in AXES)

    w = 46
    layout = {"graph": "7 processes", "composed": "1 process, 7 nodes",
              "manager": "1 process, recording itself"}[args.mode]
    print(f"scenario {scn.name}: {n} ticks at {rate:g} Hz in real time, {args.mode} mode "
          f"({layout})" + (", one busy process beside it" if args.load else ""))
    print(f"{'project: deadline misses, % of ticks':<{w}} {axes(miss_pct)}")
    print(f"{'project: slots skipped by the timer':<{w}} {skipped} of {slots} "
          f"({100.0 * skipped / slots:.2f}%)")
    print(f"{'project: missed or skipped, % of slots':<{w}} {axes(lost_pct)}")
    print(f"{'project: command latency':<{w}} p50 {plant['latency_p50_s'] * 1e3:.3f} ms, "
          f"p99 {plant['latency_p99_s'] * 1e3:.3f} ms")
    print(f"{'project: faults':<{w}} {', '.join(plant.get('faults') or []) or 'none'}")
    print(f"{'project: scheduling':<{w}} {scheduler}")
    print(f"{'baseline: bare sleep loop, % of slots missed':<{w}} {plain:6.2f} "
          f"(before {before['missed_pct']:.2f}, after {after['missed_pct']:.2f})")
    print(f"{'baseline: the same, ' + before_rt['scheduler']:<{w}} {with_rt:6.2f} "
          f"(before {before_rt['missed_pct']:.2f}, after {after_rt['missed_pct']:.2f})")
    print(f"{'baseline compared (same privileges)':<{w}} {base:6.2f}")
    print(f"{'difference, missed or skipped - baseline':<{w}} "
          + "  ".join(f"{a} {lost_pct[a] - base:+6.2f}" for a in AXES)
          + f"  (worst {worst}, points)")
    print(f"{'difference, deadline misses - baseline':<{w}} "
          + "  ".join(f"{a} {miss_pct[a] - base:+6.2f}" for a in AXES) + "  (points)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
