"""rosbag2's metadata.yaml: a fast check of its shape, and rosbags' YAML written fast.

`plain_metadata` reads the YAML parser's events (libyaml when present) without building
the document: enough to tell that the file is one YAML document, a mapping whose key
`rosbag2_bagfile_information` holds a mapping, as rosbag2 and rosbags write it. Anything
less plain (tags, anchors, a key that is not a scalar) is left to a full load by the caller.

`block_yaml` writes what rosbags writes with ruamel.yaml (`YAML(typ='safe')`,
`default_flow_style = False`: the metadata.yaml text, the same text in the MCAP file's
metadata record, and each channel's offered_qos_profiles) for the documents rosbags
builds: mappings (keys sorted), sequences, ints, bools, None and plain or empty strings,
with ruamel's line rule (a word that would pass column 80 after a key goes on a line of its
own). About 50x faster than ruamel's emitter, which took most of a short bag's write time.
Anything else (a string that needs quotes, a float) is emitted by ruamel itself.
tests/mill_bringup/test_bulkbag.py compares the two on rosbags' documents.
"""

from __future__ import annotations

import re
from io import StringIO
from typing import Any

import yaml

__all__ = ["KEY", "plain_metadata", "loader", "block_yaml", "FastSafeYAML"]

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


_WIDTH = 80  # ruamel's best_width
# no indicator, space or quote, and not a number or date (no leading digit, dot or dash)
_PLAIN = re.compile(r"[A-Za-z/_][A-Za-z0-9_./-]*\Z")
_RESOLVED = {"y", "n", "yes", "no", "on", "off", "true", "false", "null"}  # never plain here


class _Unsupported(Exception):
    pass


def _scalar(v: Any) -> str:
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        if v == "":
            return "''"
        if _PLAIN.match(v) and v.lower() not in _RESOLVED:
            return v
    raise _Unsupported


def _value(out: list[str], v: Any, column: int, indent: int) -> None:
    """The value of a mapping key (the key and ':' written, `column` after them) at mapping
    indent `indent`."""
    if isinstance(v, dict) and v:
        out.append("\n" + " " * (indent + 2))
        _mapping(out, v, indent + 2, indent + 2)
    elif isinstance(v, list) and v:
        out.append("\n")
        _sequence(out, v, indent)
    elif isinstance(v, (dict, list)):
        out.append(" {}\n" if isinstance(v, dict) else " []\n")
    else:
        text = _scalar(v)
        column += 1
        if column + len(text) > _WIDTH and column > indent + 2 and text != "''":
            out.append(" \n" + " " * (indent + 2) + text + "\n")
        else:
            out.append(" " + text + "\n")


def _mapping(out: list[str], m: dict, indent: int, column: int) -> None:
    """A block mapping whose first key starts at `column` (already indented there: after
    '- ' in a sequence), the others at `indent`."""
    first = True
    for key in sorted(m):
        if not isinstance(key, str) or not _PLAIN.match(key):
            raise _Unsupported
        if not first:
            out.append(" " * indent)
            column = indent
        first = False
        out.append(key + ":")
        _value(out, m[key], column + len(key) + 1, indent)


def _sequence(out: list[str], seq: list, indent: int) -> None:
    """A block sequence with its dashes at `indent` (indentless under a mapping key)."""
    for item in seq:
        out.append(" " * indent + "- ")
        if isinstance(item, dict) and item:
            _mapping(out, item, indent + 2, indent + 2)
        elif isinstance(item, (dict, list)):
            raise _Unsupported
        else:
            out.append(_scalar(item) + "\n")


def _ruamel(doc: Any) -> str:
    from ruamel.yaml import YAML

    y = YAML(typ="safe")
    y.default_flow_style = False
    stream = StringIO()
    y.dump(doc, stream)
    return stream.getvalue()


def block_yaml(doc: Any) -> str:
    """`doc` as ruamel's safe dumper writes it in block style (what rosbags writes)."""
    out: list[str] = []
    try:
        if isinstance(doc, dict) and doc:
            _mapping(out, doc, 0, 0)
        elif isinstance(doc, list) and doc:
            _sequence(out, doc, 0)
        elif doc == [] or doc == {}:
            out.append("[]\n" if isinstance(doc, list) else "{}\n")
        else:
            raise _Unsupported
    except _Unsupported:
        return _ruamel(doc)
    return "".join(out)


class FastSafeYAML:
    """Stands in for `ruamel.yaml.YAML` where rosbags' writer calls it
    (`YAML(typ='safe')`, `default_flow_style = False`, `dump(doc, stream)`): the same text
    through `block_yaml`; any other use goes to ruamel."""

    def __init__(self, typ: str = "rt", **kw: Any) -> None:
        self.typ = typ
        self.kw = kw
        self.default_flow_style: bool | None = None

    def dump(self, doc: Any, stream: Any) -> None:
        if self.typ == "safe" and self.default_flow_style is False and not self.kw:
            stream.write(block_yaml(doc))
            return
        from ruamel.yaml import YAML

        y = YAML(typ=self.typ, **self.kw)
        y.default_flow_style = self.default_flow_style
        y.dump(doc, stream)
