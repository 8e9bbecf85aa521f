"""ros2msg definition texts of the contract's message types, as rosbag2 stores them.

A Foxglove channel of CDR messages carries its type's definition in the `ros2msg` schema
encoding: the type's own fields, then each nested type after a line of 80 `=` and a
`MSG: pkg/Type` line, exactly the text a rosbag2 connection stores (rosbags'
`generate_msgdef`). A recorder already holds these texts; the live node takes them from
here (the Jazzy types and mill_msgs' .msg files).
"""

from __future__ import annotations

from functools import cache

from mill_bag.bagio import typestore

__all__ = ["definition", "typestore"]


@cache
def definition(msgtype: str) -> str:
    """The ros2msg definition text of `msgtype` ('pkg/msg/Type'); KeyError if unknown."""
    ts = typestore()
    if msgtype not in ts.fielddefs:
        raise KeyError(msgtype)
    return ts.generate_msgdef(msgtype, ros_version=2)[0]
