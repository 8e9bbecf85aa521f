"""Message definitions and type hashes for bag connections, cached (no typestore per run).

A rosbag2 connection stores the type's full definition text and its RIHS01 hash, which
rosbags computes from a typestore (building the Jazzy store costs about 0.1 s of every
`millctl run`). Both are pure functions of the message definitions and the rosbags version,
so they are computed once and kept in the cache directory (`mill_common.numcache.cache_dir()`, file
`msgdefs/<sha256>.json`, the key hashing the rosbags version and mill_msgs' .msg texts).
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import json
import os
import tempfile
from functools import lru_cache

from mill_common import contract as c

__all__ = ["connection_info"]


@lru_cache(maxsize=1)
def _cache_file():
    from mill_common.numcache import cache_dir

    h = hashlib.sha256(importlib.metadata.version("rosbags").encode())
    for name, text in sorted(c.msg_definitions().items()):
        h.update(name.encode() + b"\0" + text.encode() + b"\0")
    return cache_dir() / "msgdefs" / f"{h.hexdigest()}.json"


@lru_cache(maxsize=1)
def _table() -> dict[str, list[str]]:
    try:
        data = json.loads(_cache_file().read_text())
        if isinstance(data, dict):
            return {k: v for k, v in data.items() if isinstance(v, list) and len(v) == 2}
    except (OSError, ValueError):
        pass
    return {}


def connection_info(msgtype: str) -> tuple[str, str]:
    """(message definition text, RIHS01 hash) of a type known to `bagio.typestore()`, as
    rosbags' Writer.add_connection computes them; KeyError for an unknown type."""
    table = _table()
    if msgtype in table:
        msgdef, rihs01 = table[msgtype]
        return msgdef, rihs01
    from mill_bag.bagio import typestore

    ts = typestore()
    if msgtype not in ts.fielddefs:
        raise KeyError(msgtype)
    msgdef, _ = ts.generate_msgdef(msgtype, ros_version=2)
    table[msgtype] = [msgdef, ts.hash_rihs01(msgtype)]
    path = _cache_file()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".msgdefs-", suffix=".tmp")
        with os.fdopen(fd, "w") as f:
            json.dump(table, f)
        os.replace(tmp, path)
    except OSError:
        pass  # computed again next time
    return table[msgtype][0], table[msgtype][1]
