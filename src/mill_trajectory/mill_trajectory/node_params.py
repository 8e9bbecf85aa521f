"""Parameter schema of the `trajectory` node (ROS-free; the node declares it, the graph
runner checks its params file against it).

With `scenario_text` (a stored scenario, what `millctl run` passes) the path, its limits,
the settle time and the travel limits come from the scenario, planned by the loader's own
planner (`planning.scenario_trajectory`); without it, from `path` (scenario `path:` syntax),
the limits and `settle_ticks` that a user sets by hand.
"""

from __future__ import annotations

from mill_common.contract import DEFAULT_T0_NS
from mill_common.paramschema import Param, Schema
from mill_common.timing import MAX_RATE_HZ, MIN_RATE_HZ

__all__ = ["TRAJECTORY", "DEFAULT_PATH"]

DEFAULT_PATH = ("{type: inclined_circle, diameter_mm: 5, inclination_deg: 45, axis: x, "
                "start_mm: [0, 0, 0]}")

TRAJECTORY = Schema(
    Param("rate_hz", float, 1000.0, "control rate", "Hz", min=MIN_RATE_HZ,
          max=MAX_RATE_HZ),
    Param("t0_ns", int, DEFAULT_T0_NS, "stamp of tick 0", "ns", min=1),
    Param("scenario_text", str, "", "a stored scenario (YAML): when given, the path, limits, "
          "settle time and machine come from it, planned as the scenario loader plans them, "
          "and the path parameters below are not used"),
    Param("path", str, DEFAULT_PATH, "path as YAML (scenario `path:` syntax)"),
    Param("feed_m_s", float, 1.6e-3, "velocity limit along the path", "m/s", positive=True),
    Param("acceleration_m_s2", float, 5e-3, "acceleration limit", "m/s^2", positive=True),
    Param("jerk_m_s3", float, 5e-2, "jerk limit", "m/s^3", positive=True),
    Param("rapid_m_s", float, 0.0, "G0 speed of part programs; 0 = the feed", "m/s", min=0.0),
    Param("settle_ticks", int, 0, "ticks at rest appended to the motion", min=0),
    Param("model", str, "machine_default", "machine model file (its travel limits)"),
)
