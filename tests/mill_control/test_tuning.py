"""The tuned CC-PID: its axis loops meet the stated rule, at the margin the rule allows."""

from __future__ import annotations

from dataclasses import replace

import pytest

from mill_control.tuning import PidRule, pid_loop_margins, tune_pid
from mill_sim.scenario import load_scenario

RULE = PidRule()


@pytest.fixture(scope="module")
def tuned():
    scn = load_scenario("thesis_ccpid_tuned")
    return scn, {a: scn.machine.axes[a].discrete(scn.rate_hz) for a in "xyz"}


@pytest.mark.parametrize("axis", "xyz")
def test_shipped_gains_meet_the_rule_with_the_largest_integral(tuned, axis):
    scn, plants = tuned
    gains = scn.controller.axes[axis]
    m = pid_loop_margins(plants[axis], gains)
    assert m.crossover_rad_s == pytest.approx(150.0, rel=1e-6)
    assert m.phase_margin_deg >= 45.0 - 1e-6
    assert abs(m.gain_margin_db) >= 10.0 - 1e-6
    # one of the two margins is at its bound: a larger integral would break the rule
    assert min(m.phase_margin_deg - 45.0, abs(m.gain_margin_db) - 10.0) < 1e-3
    more = replace(gains, ki=gains.ki * 1.02)
    mm = pid_loop_margins(plants[axis], more)
    assert mm.phase_margin_deg < 45.0 or abs(mm.gain_margin_db) < 10.0 or \
        abs(mm.crossover_rad_s - 150.0) > 0.1


def test_the_rule_reproduces_the_shipped_x_gains(tuned):
    """The tuner itself, on X (the quickest axis), gives the scenario's gains."""
    scn, plants = tuned
    g = tune_pid(plants["x"], RULE)
    want = scn.controller.axes["x"]
    for k in ("kp", "ki", "kd"):
        assert getattr(g, k) == pytest.approx(getattr(want, k), rel=1e-8)


def test_gate_figures_of_the_tuned_loops(gated):
    """The gate's report: each axis loop at 150 rad/s with PM 45 deg; the cross-coupled loop
    (the PI of 1 V/mm, 20 V/(mm s) on the contour error) keeps PM >= 44 deg, |GM| >= 9.5 dB."""
    gate = gated("thesis_ccpid_tuned")
    for rep in gate.reports[:3]:
        (f,) = rep.axes.values()
        assert f.crossover_rad_s == pytest.approx(150.0, rel=1e-6)
        assert f.phase_margin_deg == pytest.approx(45.0, abs=1.0)
    for f in gate.reports[3].axes.values():
        assert f.phase_margin_deg >= 44.0 and abs(f.gain_margin_db) >= 9.5
