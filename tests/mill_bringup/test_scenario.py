"""Scenario loading: the shipped benchmark scenarios, units, and every kind of bad input."""

from __future__ import annotations

import math

import pytest

from mill_common.config import ConfigError
from mill_control.specs import CcPidSpec, HinfSpec
from mill_sim.scenario import load_scenario, parse_scenario, shipped_scenarios

from .conftest import CCPID, HINF, short_scenario


def test_shipped_thesis_scenarios_load_and_plan():
    names = shipped_scenarios()
    for name in ("thesis_ccpid", "thesis_ccpid_disturbed", "thesis_hinf", "thesis_hinf_disturbed"):
        assert name in names
        scn = load_scenario(name)
        assert scn.rate_hz == 1000
        # one revolution of the 5 mm circle, back at rest at the start point
        assert scn.path.length == pytest.approx(math.pi * 5e-3, rel=1e-12)
        assert scn.trajectory.position[-1] == pytest.approx([0, 0, 0], abs=1e-15)
        assert scn.n_ticks == scn.trajectory.n_ticks
        assert 9.5 < scn.n_ticks / scn.rate_hz < 11.0
    assert isinstance(load_scenario("thesis_hinf").controller, HinfSpec)
    ccpid = load_scenario("thesis_ccpid").controller
    assert isinstance(ccpid, CcPidSpec)
    assert ccpid.axes["y"].kp == pytest.approx(1.5e3)  # 1.5 V/mm in V/m
    dist = load_scenario("thesis_hinf_disturbed").disturbances
    assert len(dist) == 1 and dist[0].amplitude_m == pytest.approx(1e-4)
    assert dist[0].frequency_rad_s == 75


def test_units_are_converted_at_load():
    text = short_scenario(HINF).replace("feed_mm_s: 4", "feed_mm_min: 240")
    scn = parse_scenario(text, "t")
    assert scn.limits.velocity == pytest.approx(4e-3)
    assert scn.path.length == pytest.approx(math.pi * 1e-3)


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("feed_mm_s: 4", "feed_mm_s: -4", "must be > 0"),
        ("feed_mm_s: 4", "fed_mm_s: 4", "unknown key"),
        ("feed_mm_s: 4", "feed_mm_s: .nan", "must be finite"),
        ("feed_mm_s: 4", "feed: 4", "state the unit in the key"),
        ("rate_hz: 1000", "rate_hz: -1000", "rate_hz: must be >= 1, got -1000"),
        ("rate_hz: 1000", "rate: 1000", "did you mean 'rate_hz'"),
        ("rate_hz: 1000", "", "rate_hz: required key is missing"),
        ("diameter_mm: 1", "diamter_mm: 1", "unknown key"),
        ("diameter_mm: 1", "diameter_mm: 100", "path leaves the travel limits"),
        ("type: hinf", "type: lqr", "is not one of"),
        ("file: published_hinf", "file: no_such_controller", "no_such_controller"),
        ("seed: 3", "seed: 1.5", "expected an integer"),
    ],
)
def test_bad_input_is_refused_with_one_line(old, new, message):
    text = short_scenario(HINF)
    assert old in text
    with pytest.raises(ConfigError) as err:
        parse_scenario(text.replace(old, new), "bad")
    assert message in str(err.value)
    assert "\n" not in str(err.value)


def test_ccpid_gains_and_units():
    scn = parse_scenario(short_scenario(CCPID), "cc")
    assert scn.cross_coupled
    assert scn.controller.contour.kp == pytest.approx(400.0)
    um = parse_scenario(short_scenario(CCPID.replace("V/mm", "V/um")), "cc")
    assert um.controller.axes["x"].kp == pytest.approx(1e6)
