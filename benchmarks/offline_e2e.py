"""Wall time of whole commands as a user starts them: offline run and report of thesis_hinf.

Each command is a fresh interpreter (`python -m mill_cli.cli ...`, what the `millctl`
script runs), timed from start to exit, median of --repeat:
- `millctl run thesis_hinf --mode offline --no-plots` with the gate verdict cached (the
  second run of a scenario) and with an empty cache (the first run);
- `millctl report BAG --json --no-plots` of that bag;
beside, in the same run, the floor of any numpy program (`python -c "import numpy"`) and,
with --before REV, the same commands from the project's source at REV (extracted with
`git archive`, put first on PYTHONPATH): the figures before the change, on this machine
under its present load.

    .venv/bin/python benchmarks/offline_e2e.py [--scenario thesis_hinf] [--repeat 5]
        [--before b1965b2]
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("mill_bag", "mill_sim", "mill_graph", "mill_cli", "mill_bringup", "mill_common",
            "mill_control", "mill_plant", "mill_trajectory")


def timed(cmd: list[str], cwd: Path, env: dict[str, str]) -> float:
    t0 = time.perf_counter()
    p = subprocess.run(cmd, cwd=cwd, env=env, stdout=subprocess.DEVNULL,
                       stderr=subprocess.PIPE, text=True)
    dt = time.perf_counter() - t0
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed: {p.stderr.strip().splitlines()[-1:]}")
    return dt


def old_tree(rev: str, work: Path) -> dict[str, str]:
    """The source at `rev` under work/src; the PYTHONPATH that makes it win."""
    dest = work / f"src-{rev}"
    dest.mkdir()
    arch = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "src"], check=True,
                          capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=arch, check=True)
    return {"PYTHONPATH": os.pathsep.join(str(dest / "src" / p) for p in PACKAGES)}


def measure(label: str, extra: dict[str, str], args: argparse.Namespace, work: Path,
            py: str) -> list[tuple[str, float]]:
    """The three commands of one source tree, `args.repeat` times each."""
    cwd = work / label.replace(" ", "_")
    cwd.mkdir()
    cache = work / f"cache-{cwd.name}"
    env = {**os.environ, **extra, "MILL_CACHE_DIR": str(cache)}
    cli = [py, "-m", "mill_cli.cli"]
    runs = 0

    def run(cache_dir: Path) -> float:
        nonlocal runs
        runs += 1
        return timed(cli + ["run", args.scenario, "--mode", "offline", "--no-plots", "--out",
                            f"b{runs}"], cwd, {**env, "MILL_CACHE_DIR": str(cache_dir)})

    cold = [run(work / f"empty-{cwd.name}-{i}") for i in range(args.repeat)]
    warm = [run(cache) for _ in range(args.repeat + 1)][1:]  # the first one fills the cache
    rep = [timed(cli + ["report", "b1", "--json", "--no-plots"], cwd, env)
           for _ in range(args.repeat)]
    return [(f"{label}: run --mode offline, gate cached", statistics.median(warm)),
            (f"{label}: run --mode offline, empty cache", statistics.median(cold)),
            (f"{label}: report --json --no-plots", statistics.median(rep))]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="thesis_hinf")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--before", default="", help="git revision to compare with (e.g. b1965b2)")
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="e2e-"))
    try:
        trees: dict[str, dict[str, str]] = {"now": {}}
        if args.before:
            trees[f"at {args.before}"] = old_tree(args.before, work)
        py = sys.executable
        rows: list[tuple[str, float]] = []
        base = [timed([py, "-c", "import numpy"], work, dict(os.environ))
                for _ in range(args.repeat)]
        rows.append(("baseline: python -c 'import numpy'", statistics.median(base)))
        for label, extra in trees.items():
            rows += measure(label, extra, args, work, py)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    print(f"{args.scenario}: wall time of whole commands, median of {args.repeat} "
          "(interpreter start included)")
    for label, t in rows:
        print(f"{label:<52} {t:7.3f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
