"""`millctl robust` on the batch loop beside the per-sample offline route, same run.

The project figure is the whole command as a user runs it (`millctl robust SCENARIO
--samples N --spread F --seed S --json`, interpreter start included) and its service
in-process (`mill_sim.robust.run_robust`); the baseline is the same service with every
sample simulated by the offline loop (`batch=False`: the route before the batch loop had
the feedforward and internal-model laws). Both must give the same document (checked).
Under load the figures move; compare the ratio.

    .venv/bin/python benchmarks/robust_batch.py [--scenario contour_best] [--samples 200]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import subprocess
import sys
import time
from pathlib import Path

from mill_sim.robust import run_robust

MILLCTL = Path(sys.executable).with_name("millctl")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="contour_best")
    ap.add_argument("--samples", type=int, default=200)
    ap.add_argument("--spread", type=float, default=0.2)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    cli = [str(MILLCTL), "robust", args.scenario, "--samples", str(args.samples), "--spread",
           str(args.spread), "--seed", str(args.seed), "--json"]
    t0 = time.perf_counter()
    out = subprocess.run(cli, capture_output=True, text=True, check=True).stdout
    t_cli = time.perf_counter() - t0
    times, docs = [], []
    for batch in (True, False):
        t0 = time.perf_counter()
        with contextlib.redirect_stderr(io.StringIO()):  # the progress lines
            docs.append(run_robust(args.scenario, args.samples, args.spread, args.seed, batch))
        times.append(time.perf_counter() - t0)
    same = docs[0] == docs[1] == json.loads(out)
    print(f"{' '.join(['millctl', *cli[1:]])}")
    print(f"{'whole command (batch loop)':<40} {t_cli:8.2f} s")
    print(f"{'run_robust, batch loop':<40} {times[0]:8.2f} s")
    print(f"{'baseline: run_robust, offline per sample':<40} {times[1]:8.2f} s   "
          f"ratio {times[1] / times[0]:6.1f}x")
    print(f"documents identical: {same}")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
