"""The stability gate of a scenario: which loops are checked, with which figures."""

from __future__ import annotations

import math

import pytest

from mill_control.gate import GateError
from mill_sim.scenario import load_scenario, parse_scenario
from mill_sim.scenario_gate import gate_scenario

from .conftest import CCPID, short_scenario


def test_ccpid_gates_each_axis_then_the_cross_coupled_loop():
    gate = gate_scenario(load_scenario("thesis_ccpid"))
    assert len(gate.reports) == 4 and gate.reports[-1] is gate.cross_coupled
    d = gate.summary_dict()
    assert d["ok"] and sorted(d["axes"]) == sorted(d["cross_coupled_axes"]) == ["x", "y", "z"]
    x, y = d["axes"]["x"], d["axes"]["y"]
    # README: gains read as V/mm: X crossover 58 rad/s, PM 90 deg; Y about 3 deg of PM
    assert round(x["crossover_rad_s"]) == 58 and round(x["phase_margin_deg"]) == 90
    assert round(y["phase_margin_deg"]) == 3
    assert round(d["axes"]["z"]["crossover_rad_s"]) == 4  # "a slow Z loop (about 4 rad/s)"
    # the single-axis figures are not overwritten by the 3-axis loop's
    assert d["cross_coupled_axes"]["x"]["crossover_rad_s"] != x["crossover_rad_s"]
    assert d["max_pole_radius"] == max(r.pole_radius for r in gate.reports) < 1.0
    assert any("nearly undamped" in w for w in gate.warnings)  # Y's lightly damped mode


def test_excitation_gates_the_holding_law():
    d = gate_scenario(load_scenario("ident_x")).summary_dict()
    assert "cross_coupled_axes" not in d
    x, y, z = (d["axes"][a] for a in "xyz")
    # README: X crossover 5.7 rad/s (PM 92 deg), Y 12.7 rad/s (PM 69 deg), Z below unit gain
    assert round(x["crossover_rad_s"], 1) == 5.7 and round(x["phase_margin_deg"]) == 92
    assert round(y["crossover_rad_s"], 1) == 12.7 and round(y["phase_margin_deg"]) == 69
    assert math.isnan(z["crossover_rad_s"]) and z["phase_margin_deg"] == math.inf


def test_hinf_gates_the_discretised_published_controllers(gated):
    gate = gated("thesis_hinf")
    assert len(gate.reports) == 3 and gate.cross_coupled is None
    d = gate.summary_dict()
    assert all(f["phase_margin_deg"] >= 30 and f["gain_margin_db"] >= 6
               for f in d["axes"].values())


def test_a_scenario_threshold_refuses_with_the_axis_named():
    text = short_scenario(CCPID.replace("min_phase_margin_deg: 2.0", "min_phase_margin_deg: 5"))
    with pytest.raises(GateError, match="gate refused axis y"):
        gate_scenario(parse_scenario(text, "strict"))
