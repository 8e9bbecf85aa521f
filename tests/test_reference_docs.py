"""The generated reference pages (docs/reference/) are what the code gives today."""

from __future__ import annotations

from pathlib import Path

import pytest

from mill_cli.reference import PAGES

DOCS = Path(__file__).resolve().parents[1] / "docs" / "reference"


@pytest.mark.parametrize("name", sorted(PAGES))
def test_reference_page_matches_the_code(name):
    assert (DOCS / name).read_text() == PAGES[name]() + "\n", (
        f"docs/reference/{name} is stale: run .venv/bin/python scripts/gen_reference.py")


def test_every_verb_and_node_executable_has_a_section():
    cli, nodes = (DOCS / "cli.md").read_text(), (DOCS / "nodes.md").read_text()
    from mill_cli.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    assert all(f"## millctl {v}\n" in cli for v in sub.choices)
    for exe in ("trajectory", "plant_sim", "axis_driver", "hinf_axis", "pid_axis",
                "contour_error", "recorder", "manager", "path_viewer", "live"):
        assert f" {exe}\n" in nodes, exe
