"""One tick wiring: the offline loop steps the nodes' role objects, so it trips, holds and
records faults as the node graph does (bags identical, the fault included)."""

from __future__ import annotations

import numpy as np

from mill_bag.bagio import compare_bags, read_run
from mill_common import contract as c
from mill_graph import graph
from mill_sim.offline import simulate, write_bag
from mill_sim.scenario import parse_scenario

from .conftest import short_scenario

TRAVEL = ("duration_s: 0.3\ndisturbance:\n"
          "  - {type: step, amplitude_mm: 30, time_s: 0.1, axes: [x]}\n")


def test_travel_limit_offline_and_in_the_graph_give_identical_bags(tmp_path, domain_id):
    scn = parse_scenario(short_scenario(extra=TRAVEL), "travel")
    log = simulate(scn)
    k = 100  # the step (30 mm, beyond the model's 25 mm travel) reaches the encoder here
    assert [f[:3] for f in log.faults] == [(c.stamp_ns(k, scn.rate_hz, scn.t0_ns), "x",
                                            "TRAVEL_LIMIT")]
    assert log.safe_state == {"amplifiers_enabled": False, "brake_engaged": True,
                              "outputs_v": [0.0, 0.0, 0.0]}
    write_bag(tmp_path / "off", log)
    (tmp_path / "graph").mkdir()
    stats = graph.run_graph(scn, tmp_path / "graph" / "on", "graph", domain_id=domain_id)
    assert stats["faults"] == ["TRAVEL_LIMIT"]
    topics = [t.name for t in c.tick_topics(False)] + [c.SCENARIO.name, c.FAULT.name]
    assert compare_bags(tmp_path / "off", tmp_path / "graph" / "on", topics) == []
    run = read_run(tmp_path / "off")
    assert run.faults == log.faults
    # held at rest from the tick after the fault; the braked plant's true position frozen
    assert (run.setpoint_velocity[k + 1:] == 0.0).all()
    assert np.abs(run.setpoint_velocity[k]).max() > 1e-4
    assert (run.true_position[k + 1:] == run.true_position[k + 1]).all()
