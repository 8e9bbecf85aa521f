"""ros2msg definition texts of the contract's message types, as rosbag2 stores them.

A Foxglove channel of CDR messages carries its type's definition in the `ros2msg` schema
encoding: the type's own fields, then each nested type after a line of 80 `=` and a
`MSG: pkg/Type` line, exactly the text a rosbag2 connection stores (rosbags'
`generate_msgdef`). A recorder already holds these texts; the live node takes them from
here (the Jazzy types and mill_msgs' .msg files).
"""

from __future__ import annotations

from functools import cache, lru_cache

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from mill_common import contract as c

__all__ = ["definition", "typestore"]


@lru_cache(maxsize=1)
def typestore() -> Typestore:
    """The Jazzy typestore with mill_msgs registered (built once, about 0.1 s)."""
    ts = get_typestore(Stores.ROS2_JAZZY)
    types: dict = {}
    for name, text in c.msg_definitions().items():
        types.update(get_types_from_msg(text, name))
    ts.register(types)
    return ts


@cache
def definition(msgtype: str) -> str:
    """The ros2msg definition text of `msgtype` ('pkg/msg/Type'); KeyError if unknown."""
    ts = typestore()
    if msgtype not in ts.fielddefs:
        raise KeyError(msgtype)
    return ts.generate_msgdef(msgtype, ros_version=2)[0]
