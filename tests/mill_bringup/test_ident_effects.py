"""The docs' table of examples/ident_effects.py (real-machine effects on the identified X
model), row by row, each figure as the example computes it: the ideal, noise and drift
variants in this process (two 120 s experiments and one identification each, about 4-5 s CPU
per variant), the friction variant in processes of its own at one BLAS thread and at
OpenBLAS's default count; the 10nm row is held by test_ident_cli.py.

Each figure is compared at a tolerance derived from its conditioning (`tolerances`), and the
docs print it to the digits that tolerance leaves stable (`assert_row`).
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from mill_common.machine import load_machine_model
from mill_sim.scenario import load_scenario

from .conftest import DOCS
from .ident_figures import example, figures, loaded_openblas_threads

ROOT = Path(__file__).resolve().parents[2]
CHILD = Path(__file__).with_name("ident_figures.py")
BLAS_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")

# The output-error search (mill_plant.ident_output_error, Levenberg-Marquardt) stops where its
# cost S = |r|^2 no longer falls by more than the rounding of r: within a relative
# COST_RESOLUTION of the minimum S0. Along a root, S = S0 (1 + (dx / sigma)^2 / N) near the
# minimum (sigma the root's 1-sigma from s^2 (J'J)^-1, s^2 = S0 / N; N the record's samples), so
# the search stops anywhere within sigma sqrt(N COST_RESOLUTION) of it: where the record
# determines a root poorly (friction: sigma 0.01 rad/s, N 120 000) that reaches the printed
# digits, and another BLAS kernel or thread count, which rounds r otherwise, stops elsewhere.
# Measured on friction's zero: -0.4446516 (OpenBLAS's Haswell kernel), -0.4446526
# (Sandybridge), -0.4446550 (SkylakeX), at costs 2e-13 apart; 1e-12 bounds that with a margin.
# Two machines differ by up to twice the bound: a root's tolerance.
COST_RESOLUTION = 1e-12
# The fits (eq. 2.2, %) are well conditioned: the identification fit is the minimised cost (it
# moves to second order in dx), the verification and frequency fits to first order; between the
# three kernels friction's moved by 4e-6 at most. The tolerance is 25 times that.
FIT_TOL_PERCENT = 1e-4
DECIMALS = (5, 1, 5, 1, 5, 1, 2, 2, 2, 2)  # what the example prints, figure by figure
SIGNED = (False, True) * 3 + (False,) * 4  # the root errors print their sign


def tolerances(doc: dict[str, Any], samples: int,
               true_roots: dict[str, float]) -> list[tuple[float, float]]:
    """(value, tolerance) of each figure of a row in the printed order: per root its value
    (rad/s) and its error against the true model (%), then the four fits (%)."""
    out = []
    for k, true in true_roots.items():
        x = doc["roots"][k]
        tol = 2.0 * doc["sigma"][k] * (samples * COST_RESOLUTION) ** 0.5
        out += [(x, tol), (100.0 * (x / true - 1.0), 100.0 * tol / abs(true))]
    return out + [(f, FIT_TOL_PERCENT) for f in doc["fits"]]


def readme_rows() -> dict[str, str]:
    text = DOCS.read_text()
    block = text.split("shows what each does to the X estimate", 1)[1].split("```")[1]
    return {line.split()[0]: line for line in block.splitlines() if line.strip()}


def assert_row(variant: str, doc: dict[str, Any]) -> None:
    """Every value within its tolerance of the computed figure prints the docs' cell, at
    the cell's digits (at most the example's): so a machine whose figure differs by up to the
    tolerance prints it too. The docs' digits are those at which this holds for twice the
    tolerance."""
    cells = re.findall(r"[-+]?\d+(?:\.\d+)?", readme_rows()[variant].split(None, 1)[1])
    figs = tolerances(doc, load_scenario("ident_x").n_ticks, example().TRUE)
    assert len(cells) == len(figs) == len(DECIMALS)
    for i, (cell, (x, tol), most, signed) in enumerate(zip(cells, figs, DECIMALS, SIGNED)):
        d = len(cell.partition(".")[2])
        assert d <= most, (variant, i, cell)
        printed = {f"{v:{'+' if signed else ''}.{d}f}" for v in (x - tol, x, x + tol)}
        assert printed == {cell}, (variant, i, x, tol, cell)


@pytest.mark.parametrize("variant", ["ideal", "noise", "drift"])
def test_readme_row_of_an_effect_is_what_the_example_prints(variant, tmp_path):
    assert set(loaded_openblas_threads().values()) <= {1}  # the suite's one thread
    ex = example()
    est, r = ex.identify_variant(variant, load_machine_model(), tmp_path)
    assert_row(variant, figures(est, r))
    assert ex.format_row(variant, est, r) == readme_rows()[variant]  # all digits stable


def _child(env: dict[str, str], *args: str) -> dict[str, Any]:
    r = subprocess.run([sys.executable, str(CHILD), *args], env=env, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def test_friction_row_at_one_blas_thread_and_at_the_default():
    """The friction row is the ill-conditioned one (its roots' sigma 0.002-0.01 rad/s): its
    figures sit as few as 4 tolerances from a rounding boundary of their printed digit, every
    other row's 9 or more (drift's roots 23 or more): at such margins a thread count, which
    only reorders sums, cannot move a printed digit. Run as a child process each way (about
    5 s CPU each): with the BLAS variables unset, where the example's top sets one thread, and
    at the count OpenBLAS takes unset (one per core), asked of a bare numpy."""
    inherited = _child(dict(os.environ))["blas_threads"]
    assert set(inherited.values()) <= {1}  # the suite's setting reaches the processes it starts
    unset = {k: v for k, v in os.environ.items() if k not in BLAS_VARS}
    default = _child(unset)["blas_threads"]
    n = max(default.values(), default=1)
    runs = {"unset": (unset, dict.fromkeys(default, 1)),
            "default": ({**unset, **dict.fromkeys(BLAS_VARS, str(n))}, default)}
    for name, (env, threads) in runs.items():
        doc = _child(env, "friction")
        assert doc["blas_threads"] == threads, name
        assert_row("friction", doc)
