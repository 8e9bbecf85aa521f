"""The suite runs against a venv and a colcon install alike: tests find executables through
the ament index (`mill_graph.rosenv.executable_path`, as `ros2 run` does), never at a path
of this interpreter's prefix."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent


def test_no_test_hard_codes_the_prefix_bin_directory():
    pattern = re.compile(r"sys\.prefix\)?\s*/\s*[\"'](bin|lib)[\"']|\.venv/bin/millctl")
    offenders = [f"{p.relative_to(ROOT)}:{i}" for p in sorted(ROOT.rglob("*.py"))
                 for i, line in enumerate(p.read_text().splitlines(), 1)
                 if pattern.search(line) and p.name != Path(__file__).name]
    assert offenders == []
