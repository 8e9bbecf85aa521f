"""The planned path of a run as a `nav_msgs/Path` (CDR), from the scenario text it runs.

The scenario string (`/mill/scenario`, std_msgs/String) carries the whole run: its path,
limits, rate and t0 (a part program inline). Planned as the trajectory node plans it
(`mill_trajectory.planning.scenario_trajectory`: the setpoints, the `settle` hold
included), it gives every setpoint ahead; the path keeps at most `MAX_POSES` of them, evenly
spaced in ticks, first and last included, each stamped with its tick's stamp, in frame
`machine` (m). Foxglove's 3D panel draws it as a line.
"""

from __future__ import annotations

import struct

import numpy as np

from mill_common import contract as c
from mill_common.config import parse_yaml
from mill_common.timing import scenario_timing
from mill_live.msgdefs import typestore
from mill_trajectory.planning import scenario_trajectory
from mill_trajectory.streaming import ProgramTrajectory

__all__ = ["PLANNED_PATH", "PATH_TYPE", "MAX_POSES", "string_of_cdr", "planned_points",
           "path_cdr", "planned_path_cdr"]

PLANNED_PATH = "/mill/live/planned_path"  # the live server's own topic (not a graph topic)
PATH_TYPE = "nav_msgs/msg/Path"
MAX_POSES = 4000
_CDR_LE = b"\x00\x01"


def string_of_cdr(data: bytes) -> str:
    """The text of a serialized std_msgs/String (little-endian CDR); ValueError otherwise."""
    if len(data) < 8 or bytes(data[:2]) != _CDR_LE:
        raise ValueError(f"{len(data)} bytes: not a little-endian CDR std_msgs/String")
    (n,) = struct.unpack_from("<I", data, 4)
    if n < 1 or 8 + n > len(data) or data[7 + n] != 0:
        raise ValueError(f"string length {n} does not fit the {len(data)}-byte message")
    return bytes(data[8:7 + n]).decode("utf-8")


def planned_points(scenario_text: str, max_poses: int = MAX_POSES
                   ) -> tuple[np.ndarray, np.ndarray]:
    """(stamps [ns] (n,), setpoint positions [m] (n, 3)) of at most `max_poses` ticks of
    the run, evenly spaced; ConfigError/ValueError for a scenario that cannot be planned."""
    if max_poses < 2:
        raise ValueError(f"max_poses must be >= 2, got {max_poses}")
    rate, t0_ns = scenario_timing(parse_yaml(scenario_text, "scenario"), "scenario")
    traj = scenario_trajectory(scenario_text, rate)
    n = traj.n_ticks
    ticks = np.unique(np.round(np.linspace(0, n - 1, min(n, max_poses))).astype(np.int64))
    if isinstance(traj, ProgramTrajectory):
        pos = traj.sample(ticks)[0]
    else:
        pos = traj.position[ticks]
    stamps = t0_ns + ticks * c.period_ns(rate)
    return stamps, np.asarray(pos, dtype=float)


def path_cdr(stamps_ns: np.ndarray, points: np.ndarray, frame_id: str = c.FRAME_ID) -> bytes:
    """A nav_msgs/Path of `points` [m] (n, 3), pose i stamped `stamps_ns[i]`, the path
    stamped with the first stamp, serialized (rosbags' CDR serializer)."""
    ts = typestore()
    t = ts.types
    Time, Header = t["builtin_interfaces/msg/Time"], t["std_msgs/msg/Header"]
    Pose, Point, Quat = (t["geometry_msgs/msg/Pose"], t["geometry_msgs/msg/Point"],
                         t["geometry_msgs/msg/Quaternion"])
    PoseStamped, Path = t["geometry_msgs/msg/PoseStamped"], t[PATH_TYPE]

    def header(t_ns: int):
        sec, nsec = c.split_stamp(int(t_ns))
        return Header(stamp=Time(sec=sec, nanosec=nsec), frame_id=frame_id)

    identity = Quat(x=0.0, y=0.0, z=0.0, w=1.0)
    poses = [PoseStamped(header=header(s), pose=Pose(
        position=Point(x=float(p[0]), y=float(p[1]), z=float(p[2])), orientation=identity))
        for s, p in zip(stamps_ns, points)]
    msg = Path(header=header(stamps_ns[0] if len(stamps_ns) else 0), poses=poses)
    return bytes(ts.serialize_cdr(msg, PATH_TYPE))


def planned_path_cdr(scenario_text: str, max_poses: int = MAX_POSES) -> tuple[int, bytes]:
    """(stamp of tick 0 [ns], the serialized planned path) of a scenario text."""
    stamps, points = planned_points(scenario_text, max_poses)
    return int(stamps[0]), path_cdr(stamps, points)
