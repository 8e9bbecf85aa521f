"""rosbag2's metadata.yaml: a fast check of its shape.

`plain_metadata` reads the YAML parser's events (libyaml when present) without building
the document: enough to tell that the file is one YAML document, a mapping whose key
`rosbag2_bagfile_information` holds a mapping, as rosbag2 and rosbags write it. Anything
less plain (tags, anchors, a key that is not a scalar) is left to a full load by the caller.
"""

from __future__ import annotations

import yaml

__all__ = ["KEY", "plain_metadata", "loader"]

KEY = "rosbag2_bagfile_information"


def loader() -> type:
    """libyaml's safe loader if PyYAML was built with it (about 10x faster), else PyYAML's."""
    return getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def plain_metadata(text: str) -> bool:
    """True if `text` is one untagged, anchor-free YAML document whose top mapping has `KEY`
    holding a mapping; False if that cannot be told from the events alone. Raises
    yaml.YAMLError for text that is not YAML."""
    depth, items, docs = 0, 0, 0
    key: str | None = None
    found = False
    for e in yaml.parse(text, Loader=loader()):
        if isinstance(e, yaml.AliasEvent) or (isinstance(e, yaml.NodeEvent) and (
                e.anchor is not None or getattr(e, "tag", None) is not None)):
            return False
        if isinstance(e, yaml.DocumentStartEvent):
            docs += 1
            if docs > 1:
                return False
        elif isinstance(e, yaml.CollectionStartEvent):
            if depth == 0 and not isinstance(e, yaml.MappingStartEvent):
                return False
            if depth == 1:
                if items % 2 == 0:
                    return False  # a mapping or sequence as a key
                if key == KEY:
                    found = isinstance(e, yaml.MappingStartEvent)
                items += 1
            depth += 1
        elif isinstance(e, yaml.CollectionEndEvent):
            depth -= 1
        elif isinstance(e, yaml.ScalarEvent):
            if depth == 0:
                return False
            if depth == 1:
                if items % 2 == 0:
                    key = e.value
                elif key == KEY:
                    found = False
                items += 1
    return found
