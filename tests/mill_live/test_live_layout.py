"""The shipped Foxglove layout (share/mill_live/layouts/mill_live.json): every topic it names
is a contract topic or the live server's planned path, every message path resolves to a
field of that topic's type, and it shows what a live view is for: the contour and
following errors, every axis' command, the planned path in 3D."""

from __future__ import annotations

import json
import re
from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from rosbags.interfaces import Nodetype

from mill_common import contract as c
from mill_live.msgdefs import typestore
from mill_live.planned import PATH_TYPE, PLANNED_PATH

SOURCE = Path(__file__).resolve().parents[2] / "src/mill_live/layouts/mill_live.json"
TYPES = {t.name: t.msgtype for t in c.CONTRACT_TOPICS.values()} | {PLANNED_PATH: PATH_TYPE}
_PATH = re.compile(r"^(/[A-Za-z0-9_/]+)((?:\.[A-Za-z_]\w*(?:\[\d+\])?)*)$")


def _layout() -> dict:
    installed = Path(get_package_share_directory("mill_live")) / "layouts/mill_live.json"
    assert installed.read_bytes() == SOURCE.read_bytes()  # what the package ships
    return json.loads(installed.read_text())


def _panels(node) -> list[str]:
    if isinstance(node, str):
        return [node]
    return _panels(node["first"]) + _panels(node["second"])


def _named(layout: dict) -> list[str]:
    """Every message path (plots, raw messages) and topic (3D panel) the layout names."""
    out = []
    for pid, cfg in layout["configById"].items():
        kind = pid.split("!")[0]
        if kind == "Plot":
            out += [p["value"] for p in cfg["paths"]]
        elif kind == "3D":
            out += list(cfg["topics"])
        elif kind == "RawMessages":
            out.append(cfg["topicPath"])
        else:
            raise AssertionError(f"panel {pid}: a kind this test does not check")
    return out


def _resolve(msgtype: str, fields: str) -> str:
    """The type at a field path like `.contour_error.x` or `.position[0]` of `msgtype`
    (a message type name, or a base type such as `float64`)."""
    ts = typestore()
    for part in filter(None, fields.split(".")):
        name, _, index = part.partition("[")
        assert msgtype in ts.fielddefs, f"{msgtype} has no fields ({part})"
        defs = dict(ts.fielddefs[msgtype][1])
        assert name in defs, f"{msgtype} has no field {name}"
        kind, detail = defs[name]
        if index:
            assert kind in (Nodetype.SEQUENCE, Nodetype.ARRAY), f"{msgtype}.{name}: no sequence"
            kind, detail = detail[0]
        elif kind in (Nodetype.SEQUENCE, Nodetype.ARRAY):
            raise AssertionError(f"{msgtype}.{name}: a sequence plotted without an index")
        msgtype = detail if kind == Nodetype.NAME else detail[0]
    return msgtype


def test_the_layout_names_only_real_topics_and_fields():
    layout = _layout()
    assert sorted(_panels(layout["layout"])) == sorted(layout["configById"])
    named = _named(layout)
    assert named
    for path in named:
        m = _PATH.match(path)
        assert m, f"not a plain message path: {path}"
        topic, fields = m.groups()
        assert topic in TYPES, f"{path}: {topic} is not a contract topic"
        leaf = _resolve(TYPES[topic], fields)
        if fields:
            assert leaf in ("float64", "bool"), f"{path} plots a {leaf}"


def test_the_layout_shows_the_errors_the_commands_and_the_planned_path():
    layout = _layout()
    plotted = {p["value"] for pid, cfg in layout["configById"].items()
               if pid.startswith("Plot!") for p in cfg["paths"]}
    e = c.CONTOUR_ERROR.name
    assert {f"{e}.magnitude"} | {f"{e}.tracking_error.{a}" for a in c.AXES} <= plotted
    assert {f"{c.COMMANDS[a].name}.effort" for a in c.AXES} <= plotted
    (three_d,) = [cfg for pid, cfg in layout["configById"].items() if pid.startswith("3D!")]
    assert three_d["topics"][PLANNED_PATH]["visible"] is True
    assert three_d["followTf"] == c.FRAME_ID
