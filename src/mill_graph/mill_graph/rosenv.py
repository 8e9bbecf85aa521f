"""Where nodes are and what environment they get (light: `millctl node` imports only this).

`executable_path` resolves `<prefix>/lib/<package>/<executable>` through the ament index,
exactly as `ros2 run` does; `ros_env` is the environment of the nodes a run starts.
"""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path

from mill_common.console import UserError

__all__ = ["DISCOVERY_RANGES", "check_namespace", "executable_path", "ros_env"]


def executable_path(package: str, executable: str) -> Path:
    """`<prefix>/lib/<package>/<executable>` through the ament index, as ros2run does."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    try:
        prefix = get_package_prefix(package)
    except PackageNotFoundError:
        raise FileNotFoundError(f"package '{package}' not found in the ament index") from None
    exe = Path(prefix) / "lib" / package / executable
    if not (exe.is_file() and os.access(exe, os.X_OK)):
        raise FileNotFoundError(f"no executable '{executable}' in package '{package}' ({exe})")
    return exe


DISCOVERY_RANGES = ("LOCALHOST", "SUBNET", "SYSTEM_DEFAULT", "OFF")


def ros_env(domain_id: int | None = None, discovery: str | None = "LOCALHOST"
            ) -> dict[str, str]:
    """The environment for the nodes: this venv's ament prefix; ROS_AUTOMATIC_DISCOVERY_RANGE
    set to `discovery` (one of DISCOVERY_RANGES; None keeps the user's, as `millctl node`
    does). ROS_STATIC_PEERS is always the user's."""
    env = dict(os.environ)
    env.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    if discovery is not None:
        if discovery not in DISCOVERY_RANGES:
            raise ValueError(f"discovery must be one of {', '.join(DISCOVERY_RANGES)}, "
                             f"got {discovery!r}")
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = discovery
        env.pop("ROS_LOCALHOST_ONLY", None)
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    env["PYTHONUNBUFFERED"] = "1"
    return env


def check_namespace(namespace: str) -> str:
    """`namespace` if it is "" (the root) or a valid absolute ROS namespace, e.g. /m1."""
    if namespace and not re.fullmatch(r"(/[A-Za-z_][A-Za-z0-9_]*)+", namespace):
        raise UserError(f"namespace must be absolute, e.g. /m1 (letters, digits, _), "
                        f"got {namespace!r}")
    return namespace
