"""The offline closed loop: it tracks, it is deterministic, it honours the delay option."""

from __future__ import annotations

import numpy as np
import pytest

from mill_common.config import ConfigError
from mill_control.gate import GateError
from mill_sim.metrics import run_metrics
from mill_sim.offline import simulate
from mill_sim.scenario import parse_scenario
from mill_sim.scenario_gate import gate_scenario

from .conftest import CCPID, HINF, short_scenario


def _metrics(text: str):
    scn = parse_scenario(text, "t")
    log = simulate(scn)
    return scn, log, run_metrics(log.to_run_data(), scn.path)


def test_hinf_loop_tracks_the_circle():
    scn, log, m = _metrics(short_scenario(HINF))
    assert len(log.measured) == scn.n_ticks
    # errors of the order the source reports: tens of um, neither idle nor saturated
    for axis in "xyz":
        assert 0.5 < m["rms_um"][axis] < 60.0
        assert m["saturation_percent"][axis] == 0.0
    assert 0.5 < m["rms_um"]["true_contour"] < 60.0
    # the measured position is the 10 nm quantised true position (no disturbance here)
    meas = np.array(log.measured)
    assert np.allclose(meas / 1e-8, np.round(meas / 1e-8), atol=1e-6)
    assert np.max(np.abs(meas - np.array(log.true))) <= 0.5e-8 + 1e-15


def test_ccpid_loop_tracks_and_publishes_the_correction():
    scn, log, m = _metrics(short_scenario(CCPID))
    assert len(log.cc) == scn.n_ticks
    assert max(abs(v) for row in log.cc for v in row) > 0.0
    for axis in "xy":
        assert 0.5 < m["rms_um"][axis] < 100.0


def test_runs_are_bit_for_bit_repeatable():
    text = short_scenario(HINF, "disturbance:\n  - {type: noise, rms_um: 2, bandwidth_hz: 50}\n")
    a = simulate(parse_scenario(text, "t"))
    b = simulate(parse_scenario(text, "t"))
    assert a.measured == b.measured
    assert a.commands == b.commands


def test_one_tick_delay_changes_the_loop_but_it_stays_stable():
    _, base, m0 = _metrics(short_scenario(HINF))
    _, delayed, m1 = _metrics(short_scenario(HINF, "delay_ticks: 1\n"))
    true0, true1 = np.array(base.true), np.array(delayed.true)
    first = int(np.argmax(np.any(true0 != true1, axis=1)))
    assert first >= 2  # y_0 and y_1 cannot differ: u_-1 = u_0 = 0 here
    assert np.max(np.abs(true0 - true1)) > 1e-7
    assert m1["rms_um"]["x"] < 2 * m0["rms_um"]["x"] + 1.0


def test_disturbance_saturates_z_and_is_reported():
    text = short_scenario(HINF, "disturbance:\n  - {type: sinusoid, amplitude_um: 100, "
                                "frequency_rad_s: 75, axes: [z]}\n")
    _, log, m = _metrics(text)
    assert m["saturation_percent"]["z"] > 5.0
    assert m["saturation_percent"]["x"] == 0.0
    assert max(abs(u) for row in log.commands for u, _ in row) == pytest.approx(10.0)


def test_gate_refuses_pid_gains_read_as_volts_per_um():
    scn = parse_scenario(short_scenario(CCPID.replace("V/mm", "V/um")), "um")
    with pytest.raises(GateError, match="gate refused axis x"):
        gate_scenario(scn)
    ok = gate_scenario(parse_scenario(short_scenario(CCPID), "mm"))
    assert ok.summary_dict()["ok"]


def test_gate_accepts_published_hinf_with_its_warning():
    gate = gate_scenario(parse_scenario(short_scenario(HINF), "h"))
    d = gate.summary_dict()
    assert d["ok"] and d["max_pole_radius"] < 1.0
    assert any("-0.99993" in w for w in gate.warnings)


def test_duration_longer_than_motion_holds_the_end_point():
    scn = parse_scenario(short_scenario(HINF, "duration_s: 2.0\n"), "t")
    assert scn.n_ticks == 2000
    log = simulate(scn)
    assert log.setpoint[-1][1] == (0.0, 0.0, 0.0)
    with pytest.raises(ConfigError):
        parse_scenario(short_scenario(HINF, "duration_s: -1\n"), "t")
