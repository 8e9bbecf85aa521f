"""The docs' robustness figures (`millctl robust SCENARIO --samples 200 --spread 0.2
--seed 0`), recomputed by the service behind the command (the batch loop: seconds per
scenario) and looked up in the docs' text at its printed precision.

The docs' text is compared with its line breaks folded into spaces. The floor of a
bounded input over those plants (p95 15.7 um, 9.1 to 18.5 V) is not this command's: it is
examples/disturbance_floor.py's, pinned by test_disturbance_floor.py.
"""

from __future__ import annotations

import pytest

from mill_sim.robust import run_robust

from .conftest import DOCS

COMMAND = "`millctl robust SCENARIO --samples 200 --spread 0.2 --seed 0`"


@pytest.fixture(scope="module")
def text() -> str:
    return " ".join(DOCS.read_text().split())


def _phrase(text: str, phrase: str) -> None:
    assert phrase in text, f"the docs do not say: {phrase!r}"


def _robust(name: str) -> dict:
    doc = run_robust(name, 200, 0.2, 0)
    return {k: doc["rms_um"][k] for k in ("x", "y", "z", "contour")} | {
        "stable": doc["stable_fraction"]}


def test_contour_best_nominal_and_under_the_disturbance(text):
    _phrase(text, f"- **Robustness** ({COMMAND}:")
    nom, dist = _robust("contour_best"), _robust("contour_best_disturbed")
    assert nom["stable"] == dist["stable"] == 1.0
    _phrase(text, "contour_best is stable in all 200 samples")
    ec, ecd = nom["contour"], dist["contour"]
    _phrase(text, f"RMS Ec p50 {ec['p50']:.2f}, p95 {ec['p95']:.2f}, max {ec['max']:.2f} um "
            f"nominal (X, Y, Z p95 {nom['x']['p95']:.2f}, {nom['y']['p95']:.2f}, "
            f"{nom['z']['p95']:.2f} um)")
    _phrase(text, f"and p50 {ecd['p50']:.2f}, p95 {ecd['p95']:.1f}, max {ecd['max']:.1f} um "
            f"under the disturbance (X, Y, Z p95 {dist['x']['p95']:.1f}, "
            f"{dist['y']['p95']:.1f}, {dist['z']['p95']:.1f} um;")


def test_the_feedforward_alone_on_the_same_plants(text):
    ff = _robust("thesis_hinf_ff")
    ec = ff["contour"]
    _phrase(text, f"(`thesis_hinf_ff`, same 200 plants) gives Ec p50 {ec['p50']:.2f}, "
            f"p95 {ec['p95']:.2f}, max {ec['max']:.1f} um")
