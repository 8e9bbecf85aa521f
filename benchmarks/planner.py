"""Part-program planner: a 10,000-block program (a freeform curve as 10 um chords).

Prints, each the best of --repeat runs on this (shared, noisy) machine:
- parse and plan times (the bound: plan under 2 s), beside a same-run baseline:
  Ruckig computing as many single-segment profiles (1-DoF, same limits, rest to rest);
- sampling speed of the lazy stream (`setpoint(k)` tick by tick, as the offline loop and the
  trajectory node call it; the bound: at least 200k ticks/s), beside the eager way
  the other path types take (the thesis circle sampled whole by `sample_path`, turned into
  a `TrajectoryTable`, then looked up tick by tick: per tick of all three);
- peak memory (tracemalloc) of streaming the program at 1 kHz and at 10 kHz (ten times the
  ticks): it does not grow with the duration.

    .venv/bin/python benchmarks/planner.py [--blocks 10000] [--repeat 3]
"""

from __future__ import annotations

import argparse
import math
import time
import tracemalloc

import numpy as np

from mill_sim.scenario import load_scenario
from mill_trajectory.gcode import parse_program
from mill_trajectory.pieces import MotionLimits
from mill_trajectory.sampler import TrajectoryTable, sample_path
from mill_trajectory.streaming import plan_program

CHORD_MM = 0.01
LIMITS = MotionLimits(feed=4e-3, rapid=8e-3, acceleration=5e-2, jerk=5.0)  # 240 mm/min


def freeform_program(blocks: int) -> str:
    """A wavy spiral (radius 2 mm +- 0.3 mm) as `blocks` G1 chords of 10 um, G64 P0.001."""
    th = np.zeros(blocks + 1)
    for i in range(blocks):  # constant chord length along r(theta)
        r = 2.0 + 0.3 * math.sin(3 * th[i])
        th[i + 1] = th[i] + CHORD_MM / r
    radius = 2.0 + 0.3 * np.sin(3 * th)
    x, y = radius * np.cos(th), radius * np.sin(th)
    lines = ["G21 G90 G17 G64 P0.001", f"G0 X{x[0]:.6f} Y{y[0]:.6f}", "F240"]
    lines += [f"G1 X{a:.6f} Y{b:.6f}" for a, b in zip(x[1:], y[1:])]
    return "\n".join([*lines, "M2", ""])


def ruckig_profiles(lengths: np.ndarray) -> float:
    """Seconds for Ruckig to compute one rest-to-rest profile per length (the baseline)."""
    import ruckig

    otg = ruckig.Ruckig(1)
    inp = ruckig.InputParameter(1)
    inp.max_velocity, inp.max_acceleration = [LIMITS.feed], [LIMITS.acceleration]
    inp.max_jerk = [LIMITS.jerk]
    traj = ruckig.Trajectory(1)
    t0 = time.perf_counter()
    for length in lengths.tolist():
        inp.target_position = [length]
        otg.calculate(inp, traj)
    return time.perf_counter() - t0


def stream_rate(traj, n: int | None = None) -> float:
    n = traj.n_ticks if n is None else n
    setpoint = traj.setpoint
    t0 = time.perf_counter()
    for k in range(n):
        setpoint(k)
    return n / (time.perf_counter() - t0)


def eager_rate() -> float:
    """Ticks/s of the eager way: sample the thesis circle whole, build its table, look up."""
    scn = load_scenario("thesis_hinf")
    t0 = time.perf_counter()
    table = TrajectoryTable(sample_path(scn.path, scn.limits, scn.rate_hz))
    setpoint = table.setpoint
    for k in range(table.n_ticks):
        setpoint(k)
    return table.n_ticks / (time.perf_counter() - t0)


def stream_peak_bytes(text: str, rate_hz: float) -> tuple[int, int]:
    """(ticks, peak bytes allocated while planning and streaming every tick)."""
    tracemalloc.start()
    traj = plan_program(parse_program(text, "freeform.ngc"), LIMITS, rate_hz)
    for k in range(traj.n_ticks):
        traj.setpoint(k)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return traj.n_ticks, peak


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--blocks", type=int, default=10_000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    text = freeform_program(args.blocks)
    parse_s, plan_s, rk_s, stream, eager = [], [], [], [], []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        program = parse_program(text, "freeform.ngc")
        t1 = time.perf_counter()
        traj = plan_program(program, LIMITS, 1000.0)
        t2 = time.perf_counter()
        parse_s.append(t1 - t0)
        plan_s.append(t2 - t1)
        rk_s.append(ruckig_profiles(np.full(traj.n_pieces, CHORD_MM * 1e-3)))
        stream.append(stream_rate(traj))
        eager.append(eager_rate())
    print(f"program: {args.blocks} blocks of {CHORD_MM * 1e3:g} um, {traj.n_pieces} pieces "
          f"(lines and blends), {traj.n_ticks} ticks at 1 kHz (best of {args.repeat})")
    print(f"{'parse':<46} {min(parse_s):8.3f} s")
    print(f"{'plan (bound: < 2 s)':<46} {min(plan_s):8.3f} s   baseline: Ruckig, "
          f"{traj.n_pieces} single profiles {min(rk_s):.3f} s, ratio "
          f"{min(plan_s) / min(rk_s):.2f}")
    print(f"{'stream setpoint(k) (bound: >= 200k ticks/s)':<46} {max(stream):8,.0f} ticks/s"
          f"   baseline: eager sample + table {max(eager):,.0f} ticks/s, ratio "
          f"{max(stream) / max(eager):.2f}")
    n1, m1 = stream_peak_bytes(text, 1000.0)
    n10, m10 = stream_peak_bytes(text, 10_000.0)
    print(f"{'peak memory, plan + stream':<46} {m1 / 2**20:8.1f} MiB at {n1} ticks, "
          f"{m10 / 2**20:.1f} MiB at {n10} ticks (x{n10 / n1:.0f} ticks: x{m10 / m1:.2f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
