"""Parameter schemas of the bring-up nodes (`recorder`, `manager`, `path_viewer`).

ROS-free: the nodes declare exactly these and `graph.plan`/`plan_manager` check the
params file they write against them, as for the nodes of the other packages
(`mill_plant.node_params`, `mill_control.node_params`, `mill_trajectory.node_params`).
"""

from __future__ import annotations

from mill_common.contract import DEFAULT_T0_NS
from mill_common.paramschema import Param, Schema

__all__ = ["RECORDER", "MANAGER", "PATH_VIEWER"]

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
)

PATH_VIEWER = Schema(
    Param("rate_hz", float, 20.0, "rate of the actual path's poses (of the run's time)", "Hz",
          positive=True),
)
