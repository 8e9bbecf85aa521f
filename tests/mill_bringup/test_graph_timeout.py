"""A graph run that cannot start says, at its timeout, where each node stands."""

from __future__ import annotations

import dataclasses

import pytest
import yaml

from mill_common import contract as c
from mill_graph import graph
from mill_sim.scenario import load_scenario


def test_a_timed_out_run_prints_each_nodes_last_line(tmp_path, scenario_file, domain_id,
                                                     capfd):
    """The plant's plan asks for one readiness report more than the graph has, so tick 0
    never comes: after 8 s the run is a GraphError, and stderr holds each node's last log line
(on a loaded machine a node may not have logged anything yet; what the plant says it waits
for: test_plant_io.py)."""
    scn = load_scenario(str(scenario_file("stuck", extra="duration_s: 0.1\n")))
    nodes = graph.plan(scn, tmp_path / "bag")
    plant = next(i for i, n in enumerate(nodes) if n.executable == "plant_sim")
    ends = yaml.safe_load(nodes[plant].params["graph_endpoints"])
    ends[c.READY.name][0] += 1  # a node that does not exist
    nodes[plant] = dataclasses.replace(nodes[plant], params={
        **nodes[plant].params, "graph_endpoints": yaml.safe_dump(ends, default_flow_style=True)})
    with pytest.raises(graph.GraphError, match=r"^run did not complete within 8 s"):
        graph.run_processes(nodes, tmp_path, 8, domain_id, label="stuck")
    err = capfd.readouterr().err
    for n in nodes:
        assert f"stuck: at the timeout, {n.name}: " in err
