"""The docs' margins table (PM deg / GM dB / modulus margin per loop), recomputed by the
stability gate on the shipped scenarios and compared cell by cell at its printed precision
(one decimal for PM and GM, two for the modulus margin)."""

from __future__ import annotations

import re

import pytest

from .conftest import DOCS

# README row label -> (scenarios whose loops the row states, summary_dict group)
ROWS: dict[str, tuple[tuple[str, ...], str]] = {
    "published H-inf (`thesis_hinf`, `_ff`)": (("thesis_hinf", "thesis_hinf_ff"), "axes"),
    "tuned PID (`thesis_ccpid_tuned_nocc`)": (("thesis_ccpid_tuned_nocc",), "axes"),
    "tuned CC-PID, CC": (("thesis_ccpid_tuned",), "cross_coupled_axes"),
    "H-inf + CC (`thesis_hinf_cc`), CC": (("thesis_hinf_cc",), "cross_coupled_axes"),
    "contour_best, axis K (1 + R)": (("contour_best",), "axes"),
    "contour_best, CC (reference shift)": (("contour_best",), "cross_coupled_axes"),
}


def readme_margin_rows() -> dict[str, list[str]]:
    """scheme label -> its printed X, Y, Z cells ("PM / GM / MM")."""
    text = DOCS.read_text()
    block = text.split("- **Margins**", 1)[1].split("- **Robustness**", 1)[0]
    rows = {}
    for line in block.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 4 and re.match(r"-?\d", cells[1]):
            rows[cells[0]] = cells[1:]
    return rows


@pytest.fixture(scope="module")
def gates(gated) -> dict[str, dict]:
    """scenario -> the gate's summary_dict (computed, never the verdict cache; shared with
    test_tuning, test_internal_model and test_scenario_gate through `gated`)."""
    return {n: gated(n).summary_dict() for scns, _ in ROWS.values() for n in scns}


def cell(f: dict) -> str:
    return f"{f['phase_margin_deg']:.1f} / {f['gain_margin_db']:.1f} / {f['modulus_margin']:.2f}"


def test_readme_margins_table_is_what_the_gate_computes(gates):
    rows = readme_margin_rows()
    assert sorted(rows) == sorted(ROWS)
    for label, (scenarios, group) in ROWS.items():
        for name in scenarios:
            assert [cell(gates[name][group][a]) for a in "xyz"] == rows[label], (label, name)


def test_readme_closed_loop_pole_radius_of_the_published_loops(gated):
    """The slow plant poles the published H-inf designs cancel stay in the closed loop: the
    largest pole radius over the three axis loops, at its printed six decimals."""
    radius = gated("thesis_hinf").summary_dict()["max_pole_radius"]
    text = " ".join(DOCS.read_text().split())
    assert f"which stay in the closed loop at |z| = {radius:.6f})" in text
