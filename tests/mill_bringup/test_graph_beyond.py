"""The rows beyond the source through the node graph: lockstep bags equal offline bags.

Each new law (feedforward, internal models with the reference-shift cross-coupling, the
tuned PIDs with and without cross-coupling, the cross-coupled H-infinity loops) runs its
shipped scenario shortened to a few hundred ticks: the best controller (which carries every
new part) as separate processes, the others composed (the same nodes in one process). The
disturbed variants differ from these only on the plant side, which the graph tests of the
source's scenarios cover.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from mill_bag.bagio import compare_bags
from mill_common import contract as c
from mill_graph import graph
from mill_sim.offline import simulate, write_bag
from mill_sim.scenario import load_scenario, scenario_path

MILLCTL = str(graph.executable_path("mill_bringup", "millctl"))
CASES = [("contour_best_disturbed", "graph", 250), ("thesis_hinf_ff", "composed", 100),
         ("thesis_ccpid_tuned", "composed", 100), ("thesis_ccpid_tuned_nocc", "composed", 100),
         ("thesis_hinf_cc", "composed", 100), ("contour_adaptive_disturbed", "composed", 100)]


def _short(tmp_path: Path, name: str, ticks: int) -> Path:
    text = scenario_path(name).read_text().replace(
        "rate_hz: 1000\n", f"rate_hz: 1000\nduration_s: {ticks / 1000}\n", 1)
    p = tmp_path / f"{name}.yaml"
    p.write_text(text)
    return p


def _run(*args: str, cwd: Path) -> None:
    r = subprocess.run([MILLCTL, *args], cwd=cwd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr


@pytest.mark.parametrize(("name", "mode", "ticks"), CASES, ids=[x[0] for x in CASES])
def test_new_scenario_graph_bag_equals_offline(tmp_path, domain_id, name, mode, ticks):
    scn = _short(tmp_path, name, ticks)
    write_bag(tmp_path / "off", simulate(load_scenario(str(scn))))
    _run("run", str(scn), "--mode", mode, "--out", str(tmp_path / "on"), "--no-plots",
         "--domain-id", str(domain_id), cwd=tmp_path)
    cross = name not in ("thesis_ccpid_tuned_nocc", "thesis_hinf_ff", "contour_adaptive_disturbed")
    topics = [t.name for t in c.tick_topics(cross)] + [c.SCENARIO.name]
    assert compare_bags(tmp_path / "off", tmp_path / "on", topics) == []
