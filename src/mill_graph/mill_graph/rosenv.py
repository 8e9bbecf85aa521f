"""Where nodes are and what environment they get (light: `millctl node` imports only this).

`executable_path` resolves `<prefix>/lib/<package>/<executable>` through the ament index,
exactly as `ros2 run` does; `ros_env` is the environment of the nodes a run starts, and
`fastdds_profile_env` the Fast DDS profile a graph run gives its node processes.
"""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path

from mill_common.console import UserError

__all__ = ["DISCOVERY_RANGES", "FASTDDS_PROFILE", "check_namespace", "executable_path",
           "fastdds_profile_env", "ros_env"]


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


# The Fast DDS profile of a graph run's node processes: reliable writers repeat their
# heartbeat every 0.1 s instead of Fast DDS's 3 s. A sample a subscriber missed (one sent
# while the subscriber's process was stopped, SIGSTOP, was lost in 2 of 4 runs here, over
# shared memory and UDP alike) is sent again when the subscriber answers the next heartbeat:
# with 3 s, a node stopped for 3 s answered its tick 1-3 s after it was continued (a 5 s
# lockstep timeout tripped in 2 of 4 runs); with 0.1 s, within 0.1 s (4 of 4). Only
# timing: every QoS stays the one the node asks for (rmw_fastrtps applies it over this).
FASTDDS_PROFILE = """\
<?xml version="1.0" encoding="UTF-8" ?>
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <data_writer profile_name="mill_graph_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod><sec>0</sec><nanosec>100000000</nanosec></heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
"""
_PROFILE_VARS = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


def fastdds_profile_env(workdir: Path) -> dict[str, str]:
    """The environment entry that gives a run's node processes `FASTDDS_PROFILE` (written
    into `workdir`); none when the user names a profile file of their own (it is kept)."""
    if any(os.environ.get(v) for v in _PROFILE_VARS):
        return {}
    path = workdir / "fastdds_profile.xml"
    path.write_text(FASTDDS_PROFILE)
    return {_PROFILE_VARS[0]: str(path)}


def check_namespace(namespace: str) -> str:
    """`namespace` if it is "" (the root) or a valid absolute ROS namespace, e.g. /m1."""
    if namespace and not re.fullmatch(r"(/[A-Za-z_][A-Za-z0-9_]*)+", namespace):
        raise UserError(f"namespace must be absolute, e.g. /m1 (letters, digits, _), "
                        f"got {namespace!r}")
    return namespace
