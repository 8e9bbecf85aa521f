"""The generated reference pages: the CLI (from millctl's argparse parser) and the nodes
(executables, parameters from their schemas, topics from the contract).

`scripts/gen_reference.py` writes them to `docs/reference/`; a test renders them again and
compares, so the pages cannot drift from the code.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Iterator
from contextlib import contextmanager

from mill_common import contract as c
from mill_common.paramschema import Param, Schema

__all__ = ["cli_reference", "nodes_reference", "PAGES", "WIDTH"]

WIDTH = 100  # the help text's width, fixed so the page does not depend on the terminal

# (package, executable, default node name, what it does) of every node executable.
NODES: tuple[tuple[str, str, str, str], ...] = (
    ("mill_trajectory", "trajectory", "trajectory",
     "the S-curve setpoints r_k, each when y_k arrived"),
    ("mill_plant", "plant_sim", "plant_sim",
     "the simulated machine: samples y_k, applies u_k, safety supervisor"),
    ("mill_plant", "axis_driver", "axis_driver",
     "lifecycle driver of a real machine (or the DAQ emulator) through a backend"),
    ("mill_control", "hinf_axis", "hinf_axis",
     "one axis' H-infinity (or any LTI) law: u_k from y_k, r_k (and c_k)"),
    ("mill_control", "pid_axis", "pid_axis", "one axis' discrete PID law"),
    ("mill_control", "contour_error", "contour_error",
     "the contour error and the cross-coupling correction c_k"),
    ("mill_bag", "recorder", "recorder", "every contract message into a rosbag2 MCAP bag"),
    ("mill_graph", "manager", "manager",
     "the whole loop in one node, publishing every topic (--mode manager)"),
    ("mill_graph", "path_viewer", "path_viewer",
     "nav_msgs/Path of the desired and measured path for RViz or Foxglove"),
    ("mill_live", "live", "live",
     "the recorded topics and the planned path served to Foxglove (`millctl run --live`)"),
)
# The contract role of an executable (mill_common.contract.node_topics), where it has one.
_ROLES = {"trajectory": "trajectory", "plant_sim": "plant", "axis_driver": "plant",
          "contour_error": "contour", "recorder": "recorder", "hinf_axis": "axis",
          "pid_axis": "axis"}


@contextmanager
def _columns(width: int) -> Iterator[None]:
    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = str(width + 2)  # argparse formats to COLUMNS - 2
    try:
        yield
    finally:
        if old is None:
            del os.environ["COLUMNS"]
        else:
            os.environ["COLUMNS"] = old


def cli_reference() -> str:
    """`millctl --help` and every verb's `--help`, as Markdown."""
    from mill_cli.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    out = ["# millctl reference", "",
           "Generated from millctl's parser by `scripts/gen_reference.py`; a test checks it "
           "against the code.", "", "Verbs: " + ", ".join(f"[`{n}`](#millctl-{n})"
                                                      for n in sub.choices) + ".", ""]
    with _columns(WIDTH):
        out += ["```", parser.format_help().rstrip(), "```", ""]
        for name, p in sub.choices.items():
            out += [f"## millctl {name}", "", "```", p.format_help().rstrip(), "```", ""]
    return "\n".join(out)


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _default(p: Param) -> str:
    if p.type is str:
        return f"`{p.default!r}`" if len(repr(p.default)) <= 30 else "(long text)"
    return f"`{p.default!r}`" if p.type is not bool else f"`{str(p.default).lower()}`"


def _params_table(schema: Schema) -> list[str]:
    rows = ["| parameter | type | default | unit | range | description |",
            "|---|---|---|---|---|---|"]
    for p in schema:
        rng = p.range_text() or (", ".join(p.choices) if p.choices else "")
        rows.append(f"| `{p.name}` | {p.type.__name__} | {_default(p)} | {p.unit} | "
                    f"{_cell(rng)} | {_cell(p.description)}"
                    f"{'' if p.read_only else ' (may change while running)'} |")
    return rows


def _topics(role: str) -> list[str]:
    if role == "axis":
        nt = c.axis_topics("x", cross_coupled=True)
        note = " (axis x shown; `mill/<axis>/command` for the others)"
    else:
        nt = c.node_topics(role, cross_coupled=True, simulated=True)
        note = ""
    rows = [f"Topics{note}, `/mill/cc_correction` only when cross-coupled, "
            "`/mill/disturbance` and `/mill/true_position` only from the simulator:", "",
            "| direction | topic | type | offered QoS |", "|---|---|---|---|"]
    for direction, topics in (("publishes", nt.publishes), ("subscribes", nt.subscribes)):
        for t in topics:
            qos = ", ".join(f"{q.reliability}, {q.durability}" for q in c.offered_qos(t)) \
                if direction == "publishes" else ""
            rows.append(f"| {direction} | `{t.name}` | `{t.msgtype}` | {qos} |")
    return rows


def nodes_reference() -> str:
    """Every node executable: what it does, its parameters and its topics, as Markdown."""
    from mill_graph.graph import node_schema
    from mill_graph.node_params import PATH_VIEWER

    out = ["# Nodes, parameters and topics", "",
           "Generated from the parameter schemas (`<package>.node_params`) and the interface "
           "contract (`mill_common.contract`) by `scripts/gen_reference.py`; a test checks it "
           "against the code. Every node is started as `ros2 run PACKAGE EXECUTABLE "
           "--ros-args ...` (here: `millctl node PACKAGE EXECUTABLE --ros-args ...`); "
           "parameters are read at start unless marked otherwise. Topic names are relative "
           "(`-r __ns:=/m1` moves them), `/clock` excepted.", "",
           "| package | executable | default node name | what it does |", "|---|---|---|---|"]
    out += [f"| {pkg} | `{exe}` | `{name}` | {what} |" for pkg, exe, name, what in NODES]
    out.append("")
    for pkg, exe, _name, what in NODES:
        schema = PATH_VIEWER if exe == "path_viewer" else node_schema(exe)
        out += [f"## {pkg} {exe}", "", what[0].upper() + what[1:] + ".", ""]
        out += _params_table(schema) + [""]
        if exe in _ROLES:
            out += _topics(_ROLES[exe]) + [""]
    return "\n".join(out)


# file under docs/reference/ -> its renderer
PAGES = {"cli.md": cli_reference, "nodes.md": nodes_reference}
