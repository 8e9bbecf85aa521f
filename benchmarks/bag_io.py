"""Bag writing and reading in ticks/s: the array-speed paths beside the per-message ones.

Same run, same thesis run's arrays (--scenario, offline loop), best of --repeat:
- write: `runbag.write_run_bag` (fixed CDR layouts, MCAP chunks in bulk: what `millctl run
  --mode offline` does) beside the per-message writer it replaced (rosbags' serializer and
  `Writer.write` per message, the baseline; the two files are checked byte-identical);
- read: `bagio.read_run` (numpy over the chunk payloads) beside rosbags' AnyReader with
  per-message deserialisation (the fallback for foreign bags, and the old reader). A fast
  read takes milliseconds, so it is the best of 5 x --repeat reads (one preemption on a
  loaded machine would otherwise decide the figure).

    .venv/bin/python benchmarks/bag_io.py [--scenario thesis_hinf] [--repeat 3]
"""

from __future__ import annotations

import argparse
import filecmp
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

from rosbags.rosbag2 import StoragePlugin, Writer

from mill_bag import bagio, bagqos
from mill_bag.bagio import Encoder, _assemble, _read_rosbags, read_run
from mill_bag.runbag import write_run_bag
from mill_common import contract as c
from mill_sim.offline import simulate
from mill_sim.scenario import load_scenario


def per_message_write(path: Path, run: bagio.RunData, t0_ns: int) -> None:
    """The per-message writer: rosbags serializes and writes each message."""
    enc = Encoder()
    topics = c.tick_topics(run.cc_correction is not None) + [c.SCENARIO, c.FAULT]
    w = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    w.open()
    conns = {t.name: w.add_connection(t.name, t.msgtype, typestore=bagio.typestore(),
                                      offered_qos_profiles=bagqos.contract_qos(t))
             for t in topics}
    w.write(conns[c.SCENARIO.name], t0_ns, enc.string(run.scenario_text))
    cmd = [conns[c.COMMANDS[a].name] for a in c.AXES]
    acc, dist, true = run.setpoint_acceleration, run.disturbance, run.true_position
    assert acc is not None and dist is not None and true is not None  # an offline run's
    for k, t in enumerate(run.stamps_ns.tolist()):
        w.write(conns[c.JOINT_STATES.name], t, enc.joint_state(t, run.measured[k]))
        w.write(conns[c.SETPOINT.name], t, enc.setpoint(
            t, run.setpoint[k], run.setpoint_velocity[k], acc[k],
            run.tangent[k]))
        w.write(conns[c.CONTOUR_ERROR.name], t, enc.contour(
            t, run.tracking[k], run.contour[k], float(run.contour_magnitude[k])))
        if run.cc_correction is not None:
            w.write(conns[c.CC_CORRECTION.name], t, enc.vector3_stamped(t, run.cc_correction[k]))
        for j in range(3):
            w.write(cmd[j], t, enc.command(t, float(run.effort[k, j]), bool(run.saturated[k, j])))
        w.write(conns[c.DISTURBANCE.name], t, enc.vector3_stamped(t, dist[k]))
        w.write(conns[c.TRUE_POSITION.name], t, enc.point_stamped(t, true[k]))
    w.close()


def stretched(run: bagio.RunData, n: int) -> bagio.RunData:
    """The run's rows repeated up to n ticks, stamps continued at the same period."""
    import dataclasses

    import numpy as np

    idx = np.arange(n) % len(run.stamps_ns)
    period = int(run.stamps_ns[1] - run.stamps_ns[0])
    fields: dict[str, Any] = {}
    for f in dataclasses.fields(run):
        v = getattr(run, f.name)
        if isinstance(v, np.ndarray) and f.name != "stamps_ns" and len(v) == len(run.stamps_ns):
            fields[f.name] = v[idx]
    fields["stamps_ns"] = run.stamps_ns[0] + period * np.arange(n, dtype=np.int64)
    return dataclasses.replace(run, **fields)


def best(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="thesis_hinf")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--ticks", type=int, default=0,
                    help="repeat the run's rows up to this many ticks (stamps continued): the "
                    "rate of long runs, past the fixed cost of a bag's metadata")
    args = ap.parse_args()
    scn = load_scenario(args.scenario)
    run = simulate(scn).to_run_data()
    if args.ticks:
        run = stretched(run, args.ticks)
    n = len(run.stamps_ns)
    work = Path(tempfile.mkdtemp(prefix="bag_io-"))
    try:
        count = [0]

        def fresh(kind: str) -> Path:
            count[0] += 1
            d = work / f"{kind}{count[0]}"
            d.mkdir()
            return d / "bag"

        bulk = best(lambda: write_run_bag(fresh("b"), run, scn.t0_ns), args.repeat)
        a = work / "b1" / "bag"
        # before the per-message baselines, whose millions of small objects leave a heap
        # that makes later large allocations fault in fresh pages (as `millctl report`,
        # a process that did nothing else)
        fast = best(lambda: read_run(a), 5 * args.repeat)
        per = best(lambda: per_message_write(fresh("p"), run, scn.t0_ns), args.repeat)
        b = work / f"p{args.repeat + 1}" / "bag"
        same = filecmp.cmp(a / "bag.mcap", b / "bag.mcap", shallow=False)
        slow = best(lambda: _assemble(a, *_read_rosbags(a, None)), max(1, args.repeat - 1))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    msgs = n * (len(c.tick_topics(run.cc_correction is not None))) + 1
    print(f"scenario {scn.name}: {n} ticks, {msgs} messages (best of {args.repeat})")
    print(f"{'write, bulk (millctl run --mode offline)':<46} {n / bulk:>12,.0f} ticks/s "
          f"({bulk:.3f} s)")
    print(f"{'baseline: write per message (rosbags)':<46} {n / per:>12,.0f} ticks/s "
          f"({per:.3f} s)  ratio {per / bulk:.1f}x; files identical: {same}")
    print(f"{'read, numpy over chunks (millctl report)':<46} {n / fast:>12,.0f} ticks/s "
          f"({fast:.3f} s, best of {5 * args.repeat})")
    print(f"{'baseline: read per message (rosbags AnyReader)':<46} {n / slow:>12,.0f} ticks/s "
          f"({slow:.3f} s)  ratio {slow / fast:.1f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
