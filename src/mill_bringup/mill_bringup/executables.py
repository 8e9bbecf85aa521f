"""The executables mill_bringup installs (`ros2 run mill_bringup <name>`).

`millctl` is mill_cli's command line. `recorder`, `manager` and `path_viewer` are the nodes
of mill_bag and mill_graph under the names this package has always installed them by, so
scripts that start them from mill_bringup keep working; the graph runner starts them from
their own packages (`ros2 run mill_bag recorder`, `ros2 run mill_graph manager`).
"""

from __future__ import annotations

from mill_bag.recorder_node import main as recorder
from mill_cli.cli import main as millctl
from mill_graph.manager_node import main as manager
from mill_graph.path_viewer_node import main as path_viewer

__all__ = ["millctl", "recorder", "manager", "path_viewer"]
