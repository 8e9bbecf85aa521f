"""Long offline runs in bounded memory: the chunked run writes the bag the whole-run writer
writes, byte for byte, with the same figures; memory does not grow with the run's length."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mill_bag.runbag import write_run_bag
from mill_sim import longrun, offline
from mill_sim.metrics import run_metrics
from mill_sim.scenario import parse_scenario

from .conftest import short_scenario

NOISY = "disturbance:\n  - {type: noise, rms_um: 0.05, bandwidth_hz: 100}\n"


def _rss_mb() -> float:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * 4096 / 1e6


def test_chunked_offline_run_equals_the_whole_run(tmp_path: Path):
    scn = parse_scenario(short_scenario(extra=NOISY + "duration_s: 1.2\n"), "noisy")
    whole = offline.simulate(scn).to_run_data()
    write_run_bag(tmp_path / "whole" / "b", whole, scn.t0_ns)
    res = longrun.run_offline(scn, tmp_path / "chunked" / "b", chunk_ticks=97)
    assert (tmp_path / "chunked" / "b" / "b.mcap").read_bytes() == \
        (tmp_path / "whole" / "b" / "b.mcap").read_bytes()
    want = run_metrics(whole, scn.path)
    for key in ("rms_um", "max_um", "saturation_percent"):
        for k, v in want[key].items():
            assert res.metrics[key][k] == pytest.approx(v, rel=1e-12, abs=1e-300), (key, k)
    assert res.metrics["n_ticks"] == scn.n_ticks == 1200
    assert np.array_equal(res.plot_run.measured, whole.measured)  # short: nothing thinned
    assert np.array_equal(res.plot_run.stamps_ns, whole.stamps_ns)


def test_long_offline_run_memory_does_not_grow(tmp_path: Path, monkeypatch):
    """100k ticks in chunks of 10k: resident memory after any later chunk stays within 60 MB
    of that after the third. A whole-run log grows by about 4 kB per tick, 40 MB a chunk
    (280 MB over the seven chunks measured); the allocator alone makes steps of up to about
    20 MB. The plot's thinned copy, which grows to PLOT_POINTS ticks (about 12 MB), is kept
    small here."""
    monkeypatch.setattr(longrun, "PLOT_POINTS", 1000)
    monkeypatch.setattr(longrun, "FULL_TICKS", 1000)
    scn = parse_scenario(short_scenario(extra=NOISY + "duration_s: 100\n"), "long")
    seen: list[float] = []
    orig = offline.simulate

    def measured(scn, progress=None, on_chunk=None, chunk_ticks=offline.CHUNK_TICKS):
        def chunk(log):
            on_chunk(log)
            seen.append(_rss_mb())
        return orig(scn, progress, on_chunk=chunk, chunk_ticks=chunk_ticks)

    offline.simulate = measured
    try:
        res = longrun.run_offline(scn, tmp_path / "long", chunk_ticks=10_000)
    finally:
        offline.simulate = orig
    assert len(seen) == 10 and res.metrics["n_ticks"] == 100_000
    print(f"resident memory per chunk (MB): {[round(m) for m in seen]}")
    assert max(seen[3:]) - seen[2] < 60, seen
    assert len(res.plot_run.stamps_ns) == 1000  # every 100th tick: at most PLOT_POINTS
