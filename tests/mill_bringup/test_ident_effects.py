"""The docs' table of examples/ident_effects.py (real-machine effects on the identified X
model), row by row as the example prints it: the ideal, noise, drift and friction variants
are recomputed (two 120 s experiments and one identification each, about 4-5 s CPU per
variant); the 10nm row is held by test_ident_cli.py."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

import pytest

from mill_common.machine import load_machine_model

from .conftest import DOCS

ROOT = Path(__file__).resolve().parents[2]


def _example() -> ModuleType:
    spec = importlib.util.spec_from_file_location("ident_effects",
                                                  ROOT / "examples" / "ident_effects.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def readme_rows() -> dict[str, str]:
    text = DOCS.read_text()
    block = text.split("shows what each does to the X estimate", 1)[1].split("```")[1]
    return {line.split()[0]: line for line in block.splitlines() if line.strip()}


@pytest.mark.parametrize("variant", ["ideal", "noise", "drift", "friction"])
def test_readme_row_of_an_effect_is_what_the_example_prints(variant, tmp_path):
    ex = _example()
    row = ex.format_row(variant, *ex.identify_variant(variant, load_machine_model(), tmp_path))
    assert row == readme_rows()[variant]
