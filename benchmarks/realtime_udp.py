"""Real time at 1 kHz through the UDP backend: the manager driving the DAQ emulator, one
busy core beside it, against a bare Python sleep loop beside the same load, same run.

The project: `millctl run SCENARIO --mode manager --realtime --plant axis_driver --backend
udp` for --seconds of the scenario (a copy with `duration_s`): the manager's one loop
thread reads the encoders and writes the commands of each 1 ms tick through two UDP
exchanges with the DAQ emulator process millctl starts for the run (both SCHED_FIFO 50 where
permitted). Its figures are summary.json's `plant`: deadline misses (ticks that start a slot
or more late), command latency p50/p99 (slot start to commands published), the worst gap
between two ticks' commands written to the machine, and the DAQ exchange's round trip
p50/p99/max. `--with-sim` adds the same manager over the in-process simulator (no UDP), to
tell what the I/O boundary costs.

The baseline, run just before and just after, beside the same busy process, for the same
number of slots: the bare sleep loop of `realtime_1khz.py` (it sleeps to each 1 ms slot on
a monotonic deadline and counts the slots it did not wake up in; its longest time between
two wake-ups is its worst gap), as is and with the project's privileges (SCHED_FIFO 50);
the project is compared with the one of the same privileges: the difference in points and
the ratio of the miss rates.

    .venv/bin/python benchmarks/realtime_udp.py [--seconds 5] [--no-load] [--with-sim]
"""

from __future__ import annotations

import argparse
import math
import shutil
import tempfile
import time
from pathlib import Path

from benchlib import GraphError, busy_process, log, project_manager, short_scenario
from realtime_1khz import baselines

from mill_common.contract import AXES
from mill_sim.scenario import load_scenario

UDP = ("--plant", "axis_driver", "--backend", "udp")


def _ms(v: float | None) -> str:
    return f"{v * 1e3:.3f} ms" if v is not None and math.isfinite(v) else "-"


def _ratio(a: float, b: float) -> str:
    return f"{a / b:.2f}x" if b > 0 else ("1.00x" if a == 0 else "inf")


def main() -> int:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n")[0],
        epilog="Progress goes to stderr, the figures to stdout.")
    ap.add_argument("--seconds", type=float, default=5.0,
                    help="real-time seconds of the scenario (default 5)")
    ap.add_argument("--scenario", default="thesis_hinf",
                    help="shipped scenario name or YAML file (default thesis_hinf)")
    ap.add_argument("--no-load", action="store_true",
                    help="without the busy process (default: one beside everything)")
    ap.add_argument("--with-sim", action="store_true",
                    help="also the manager over the in-process simulator (no UDP)")
    ap.add_argument("--domain-id", type=int, default=230, help="ROS_DOMAIN_ID of the run")
    ap.add_argument("--keep", action="store_true", help="keep the work directory (logs, bag)")
    args = ap.parse_args()
    if not 0.1 <= args.seconds <= 120:
        ap.error("--seconds must be in [0.1, 120]")

    tmp = Path(tempfile.mkdtemp(prefix="realtime_udp."))
    load = None
    runs: dict[str, dict] = {}
    try:
        rate = load_scenario(args.scenario).rate_hz
        n = round(args.seconds * rate)
        scn_arg = short_scenario(args.scenario, n, tmp)
        scn = load_scenario(scn_arg)
        log(f"{scn.name}: {n} slots at {rate:g} Hz; baseline, manager over udp"
            + (", manager over sim" if args.with_sim else "") + f", baseline (work dir {tmp})")
        load = None if args.no_load else busy_process()
        before, before_rt = baselines(n, rate)
        for label, extra in (("udp", UDP), *((("sim", ()),) if args.with_sim else ())):
            work = tmp / label
            work.mkdir()
            t0 = time.monotonic()
            runs[label] = project_manager(scn_arg, work, args.domain_id,
                                          120.0 + 5 * args.seconds, True, extra)["plant"]
            log(f"  manager over {label}: done in {time.monotonic() - t0:.1f} s with start-up")
        after, after_rt = baselines(n, rate)
    except (GraphError, ValueError) as exc:
        log(f"realtime_udp: error: {exc} (work dir kept: {tmp})")
        return 1
    finally:
        if load is not None:
            load.kill()
            load.wait()
    if not args.keep:
        shutil.rmtree(tmp, ignore_errors=True)

    udp = runs["udp"]
    scheduler = udp.get("scheduler", "SCHED_OTHER")
    fifo = scheduler.startswith("SCHED_FIFO")
    base_b, base_a = (before_rt, after_rt) if fifo else (before, after)
    base_pct = (base_b["missed_pct"] + base_a["missed_pct"]) / 2
    base_gap = max(base_b["worst_gap_s"], base_a["worst_gap_s"])
    w = 46
    print(f"scenario {scn.name}: {n} ticks at {rate:g} Hz in real time, manager mode; "
          "manager/udp: through the DAQ emulator (UDP loopback)"
          + (", manager/sim: the in-process simulator" if args.with_sim else "")
          + ("" if args.no_load else "; one busy process beside it"))
    for label, plant in runs.items():
        ticks = plant["ticks"]
        miss = max(plant["deadline_misses"][a] for a in AXES)
        pct = 100.0 * miss / ticks
        name = f"manager/{label}"
        print(f"{name + ': deadline misses':<{w}} {miss} of {ticks} ticks ({pct:.2f}%)")
        print(f"{name + ': command latency':<{w}} p50 {_ms(plant['latency_p50_s'])}, "
              f"p99 {_ms(plant['latency_p99_s'])}")
        print(f"{name + ': worst gap between ticks':<{w}} {_ms(plant.get('worst_gap_s'))}")
        link = plant.get("link")
        if link:
            print(f"{name + ': DAQ exchange round trip':<{w}} p50 "
                  f"{_ms(link['exchange_p50_s'])}, p99 {_ms(link['exchange_p99_s'])}, max "
                  f"{_ms(link['exchange_max_s'])} ({link['exchanges']} exchanges, "
                  f"{link['retries']} retries)")
        print(f"{name + ': faults, scheduling':<{w}} "
              f"{', '.join(plant.get('faults') or []) or 'none'}; {plant.get('scheduler')}")
        print(f"{name + ': vs baseline':<{w}} {pct - base_pct:+.2f} points, "
              f"{_ratio(pct, base_pct)} the baseline's miss rate; worst gap "
              f"{_ratio(plant.get('worst_gap_s') or 0.0, base_gap)} the baseline's")
    print(f"{'baseline: bare sleep loop, % of slots missed':<{w}} "
          f"{(before['missed_pct'] + after['missed_pct']) / 2:6.2f} "
          f"(before {before['missed_pct']:.2f}, after {after['missed_pct']:.2f})")
    print(f"{'baseline: the same, ' + before_rt['scheduler']:<{w}} "
          f"{(before_rt['missed_pct'] + after_rt['missed_pct']) / 2:6.2f} "
          f"(before {before_rt['missed_pct']:.2f}, after {after_rt['missed_pct']:.2f})")
    print(f"{'baseline compared (same privileges)':<{w}} {base_pct:6.2f}; worst gap "
          f"{_ms(base_gap)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
