"""Parameter schemas of the graph-running nodes (`manager`, `path_viewer`).

ROS-free: the nodes declare exactly these and `mill_graph.graph.plan`/`plan_manager` check the
params file they write against them, as for the nodes of the other packages
(`mill_plant.node_params`, `mill_control.node_params`, `mill_trajectory.node_params`).
"""

from __future__ import annotations

from mill_common.paramschema import Param, Schema
from mill_plant.node_params import BACKEND

__all__ = ["MANAGER", "PATH_VIEWER"]

MANAGER = Schema(
    Param("scenario_text", str, "", "the scenario YAML to run (as stored in bags)"),
    Param("realtime", bool, False, "sample on a wall deadline at the rate"),
    Param("expect_recorder", bool, True, "wait for the recorder's ready flag before tick 0"),
    Param("ack_every", int, 500, "lockstep: ticks between waits for the recorder's "
          "acknowledgements (below the depth of 1000)", min=1, max=999),
    Param("stats_file", str, "", "write run figures (JSON) here"),
    Param("output", str, "", "record the bag here, in this process (a directory that must "
          "not exist; '' = a recorder node records)"),
    Param("rt_priority", int, 0, "real time: SCHED_FIFO priority of the loop thread when the "
          "OS permits it (0 = normal scheduling)", min=0, max=99),
) + BACKEND  # the machine side's backend: `sim` (the scenario's simulator), `udp` (a DAQ)

PATH_VIEWER = Schema(
    Param("rate_hz", float, 20.0, "rate of the actual path's poses (of the run's time)", "Hz",
          positive=True),
)
