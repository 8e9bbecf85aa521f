"""Parameter schema of the `live` node (ROS-free; the node declares exactly these)."""

from __future__ import annotations

from mill_common.paramschema import Param, Schema
from mill_live.server import DEFAULT_HOST, DEFAULT_PORT

__all__ = ["LIVE"]

LIVE = Schema(
    Param("host", str, DEFAULT_HOST, "address to serve the Foxglove WebSocket on "
          "(127.0.0.1: this machine only; 0.0.0.0: every interface)"),
    Param("port", int, DEFAULT_PORT, "WebSocket port (0: any free port, logged)", min=0,
          max=65535),
    Param("planned_path", bool, True, "publish each scenario's planned path "
          "(/mill/live/planned_path, nav_msgs/Path)"),
)
