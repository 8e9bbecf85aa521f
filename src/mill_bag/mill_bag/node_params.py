"""Parameter schemas of the recorder node (`recorder`).

ROS-free: the node declares exactly these and `mill_graph.graph.plan`/`plan_manager` check the
params file they write against them, as for the nodes of the other packages
(`mill_plant.node_params`, `mill_control.node_params`, `mill_trajectory.node_params`).
"""

from __future__ import annotations

from mill_common.contract import DEFAULT_T0_NS
from mill_common.paramschema import Param, Schema

__all__ = ["RECORDER"]

RECORDER = Schema(
    Param("output", str, "", "bag directory to create (must not exist)"),
    Param("cross_coupled", bool, False, "record /mill/cc_correction too"),
    Param("simulated", bool, True, "record the simulation-only topics too"),
    Param("expected_ticks", int, 0, "close and exit after this many ticks (0 = until "
          "stopped)", min=0),
    Param("t0_ns", int, DEFAULT_T0_NS, "log time of the scenario string", "ns", min=1),
    Param("drain_s", float, 0.0, "real time: wait this long after the last measurement, then "
          "finish (0 = wait for every topic)", "s", min=0.0),
)
