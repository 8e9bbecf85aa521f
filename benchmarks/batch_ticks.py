"""Batch simulation: aggregate closed-loop ticks/s at N samples beside the per-tick loop.

`mill_sim.batch.BatchLoop` steps N copies of the scenario's loop (here the nominal
machine N times; varied machines cost the same) for --ticks ticks, per-sample metrics
without the true-contour distance (`true_contour=False`; with it: the second column);
the baseline, in the same run, is the offline per-tick loop (`offline.simulate`) of the same
scenario. Both are timed over the stepping only (no set-up, no bag). Best of --repeat.

    .venv/bin/python benchmarks/batch_ticks.py [--scenario thesis_hinf] [--sizes 1,100,1000]
"""

from __future__ import annotations

import argparse

from mill_sim.batch import BatchLoop
from mill_sim.offline import simulate
from mill_sim.scenario import load_scenario


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="thesis_hinf")
    ap.add_argument("--sizes", default="1,100,1000")
    ap.add_argument("--ticks", type=int, default=2000, help="ticks per batch run")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    scn = load_scenario(args.scenario)
    base = max(scn.n_ticks / simulate(scn).elapsed_s for _ in range(args.repeat))
    print(f"scenario {scn.name}, {args.ticks} ticks per batch run (best of {args.repeat})")
    print(f"{'baseline: per-tick loop (offline.simulate)':<40} {base:>12,.0f} ticks/s")
    for n in (int(s) for s in args.sizes.split(",")):
        rates = []
        for true_contour in (False, True):
            best = 0.0
            for _ in range(args.repeat):
                loop = BatchLoop.from_scenario(scn, n=n)
                r = loop.run(n_ticks=args.ticks, true_contour=true_contour)
                best = max(best, n * args.ticks / r.elapsed_s)
            rates.append(best)
        print(f"{f'batch N={n}':<40} {rates[0]:>12,.0f} ticks/s  ratio {rates[0] / base:6.2f}"
              f"   (with true contour: {rates[1]:,.0f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
