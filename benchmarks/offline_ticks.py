"""Offline closed-loop speed: ticks per second of the full 3-axis H-infinity scenario.

Beside it, in the same run, a bare Python loop of the same three plants (the same Stepper
objects) with a trivial proportional law, so the ratio says what the project's loop costs
over the unavoidable plant stepping on this (shared, noisy) machine. Bag writing is timed
apart. Each figure is the best of --repeat runs. Under load a whole run of the loop (0.1-0.3
s) is preempted where the much shorter bare run is not, so both are also timed in windows
of the same length (the ticks between two of the loop's progress reports, n/20) and the
best window of each is compared: the per-tick cost of each, undisturbed.

    .venv/bin/python benchmarks/offline_ticks.py [--scenario thesis_hinf] [--repeat 3]
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

from mill_common.contract import AXES
from mill_plant.sim import AxisPlant
from mill_sim.offline import simulate, write_bag
from mill_sim.scenario import load_scenario


def bare_loop(scn, n: int) -> float:
    """Same plants, trivial law u = kp (r - y), no trajectory table, no logging; ticks/s."""
    plants = [AxisPlant(scn.machine.axes[a], scn.rate_hz) for a in AXES]
    px, py, pz = plants
    ref = scn.trajectory.position.tolist()
    kp = 1e3
    t0 = time.perf_counter()
    for k in range(n):
        r = ref[k]
        yx, yy, yz = px.output(), py.output(), pz.output()
        px.apply(kp * (r[0] - yx))
        py.apply(kp * (r[1] - yy))
        pz.apply(kp * (r[2] - yz))
    return n / (time.perf_counter() - t0)


def bare_window(scn, n: int, width: int) -> float:
    """The bare loop's best `width`-tick window (ticks/s)."""
    plants = [AxisPlant(scn.machine.axes[a], scn.rate_hz) for a in AXES]
    px, py, pz = plants
    ref = scn.trajectory.position.tolist()
    kp = 1e3
    best = float("inf")
    for start in range(0, n - width + 1, width):
        t0 = time.perf_counter()
        for k in range(start, start + width):
            r = ref[k]
            yx, yy, yz = px.output(), py.output(), pz.output()
            px.apply(kp * (r[0] - yx))
            py.apply(kp * (r[1] - yy))
            pz.apply(kp * (r[2] - yz))
        best = min(best, time.perf_counter() - t0)
    return width / best


def loop_window(scn) -> tuple[float, int]:
    """The closed loop's best window between two progress reports (ticks/s, width)."""
    marks: list[tuple[int, float]] = []
    simulate(scn, progress=lambda k, _n: marks.append((k, time.perf_counter())))
    inner = marks[:-1]  # the last report comes after the loop (the log's transpose)
    best = max((k1 - k0) / (t1 - t0) for (k0, t0), (k1, t1) in zip(inner, inner[1:]))
    return best, inner[1][0] - inner[0][0]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="thesis_hinf")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    scn = load_scenario(args.scenario)
    n = scn.n_ticks
    full, bare, write, wloop, wbare = [], [], [], [], []
    for _ in range(args.repeat):
        log = simulate(scn)
        full.append(n / log.elapsed_s)
        bare.append(bare_loop(scn, n))
        rate, width = loop_window(scn)
        wloop.append(rate)
        wbare.append(bare_window(scn, n, width))
        tmp = Path(tempfile.mkdtemp())
        t0 = time.perf_counter()
        write_bag(tmp / "bag", log)
        write.append(time.perf_counter() - t0)
        shutil.rmtree(tmp)
    f, b, w = max(full), max(bare), min(write)
    print(f"scenario {scn.name}: {n} ticks at {scn.rate_hz:g} Hz (best of {args.repeat})")
    print(f"{'closed loop (millctl run --mode offline)':<44} {f:>10,.0f} ticks/s "
          f"({f / scn.rate_hz:,.0f}x real time)")
    print(f"{'baseline: bare loop, same plants, P law':<44} {b:>10,.0f} ticks/s")
    print(f"{'ratio closed loop / baseline':<44} {f / b:>10.2f}")
    print(f"{f'best {width}-tick window: closed loop':<44} {max(wloop):>10,.0f} ticks/s")
    print(f"{f'best {width}-tick window: bare loop':<44} {max(wbare):>10,.0f} ticks/s")
    print(f"{'ratio of the best windows':<44} {max(wloop) / max(wbare):>10.2f}")
    print(f"{'bag writing (MCAP, all contract topics)':<44} {w:>10.2f} s "
          f"({n / w:,.0f} ticks/s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
