"""Tests for mill_control.gate: the stability gate on the thesis loops at 1 kHz."""

import math

import numpy as np
import pytest

from mill_common.lti import modal_from_tf
from mill_common.machine import load_machine_model
from mill_control.gate import (
    GateError,
    GateThresholds,
    check_axis,
    check_cross_coupled,
    enforce,
)
from mill_control.hinf import LtiAxisController, load_controller_file, shipped_controller_path
from mill_control.pid import PidGains, pid_system

RATE = 1000.0
DT = 1.0 / RATE
AXES = ("x", "y", "z")
PID = {"x": (1.0, 0.01, 0.0005, 100.0), "y": (1.5, 0.01, 0.0005, 100.0),
       "z": (1.0, 0.01, 0.0005, 100.0)}
CC = (0.4, 0.005, 0.0005, 100.0)
STABILITY_ONLY = GateThresholds(min_gain_margin_db=0.0, min_phase_margin_deg=0.0)

# the note's continuous-time figures of the published loops
NOTE_PM = {"x": 91.0, "y": 74.0, "z": 90.0}
NOTE_WC = {"x": 160.0, "y": 119.0, "z": 119.0}


@pytest.fixture(scope="module")
def model():
    return load_machine_model()


@pytest.fixture(scope="module")
def plants(model):
    return {ax: model.axes[ax].discrete(RATE) for ax in AXES}


@pytest.fixture(scope="module")
def hinf():
    return load_controller_file(shipped_controller_path("published_hinf"))


def _pid(gains, unit):
    return pid_system(PidGains.from_unit(*gains, unit), DT)


def _tangents_inclined_circle(n=24):
    """Tangents of a circle in a plane inclined 45 deg about the x axis."""
    th = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    c = math.cos(math.pi / 4)
    return np.stack([-np.sin(th), np.cos(th) * c, np.cos(th) * c], axis=1)


def _continuous_pm(model, ctrl, ax):
    w = np.geomspace(10.0, 1e3, 20001)
    loop = ctrl.freqresp(w) * model.axes[ax].continuous().freqresp(w)
    i = np.nonzero(np.diff(np.sign(np.abs(loop) - 1.0)))[0][-1]
    return w[i], 180.0 + math.degrees(np.angle(loop[i]))


def test_published_hinf_accepted_with_note_margins(plants, hinf, model):
    for ax in AXES:
        ctrl = LtiAxisController(hinf[ax], RATE, "tustin").discrete
        rep = enforce(check_axis(plants[ax], ctrl, axis=ax))
        f = rep.axes[ax]
        assert rep.ok and f.pole_radius < 1.0
        # at 1 kHz: within 5 deg / 15 % of the note's continuous figures
        assert f.phase_margin_deg == pytest.approx(NOTE_PM[ax], abs=5.0)
        assert f.crossover_rad_s == pytest.approx(NOTE_WC[ax], rel=0.15)
        assert f.gain_margin_db > 10.0
        # and the continuous loop minus the half-sample delay of ZOH + sampling
        wc, pm_c = _continuous_pm(model, hinf[ax], ax)
        assert pm_c == pytest.approx(NOTE_PM[ax], abs=1.5)
        assert f.crossover_rad_s == pytest.approx(wc, rel=0.01)
        assert f.phase_margin_deg == pytest.approx(pm_c - math.degrees(wc * DT / 2), abs=1.0)
        assert ax in rep.summary()


def test_kx_tustin_pole_warned(plants, hinf):
    ctrl = LtiAxisController(hinf["x"], RATE, "tustin").discrete
    rep = check_axis(plants["x"], ctrl, axis="x")
    assert any("controller has a nearly undamped mode at z = -0.99993" in w
               for w in rep.warnings)
    reduced = LtiAxisController(hinf["x"], RATE, reduce_above_rad_s=1e4).discrete
    rep = enforce(check_axis(plants["x"], reduced, axis="x"))
    assert rep.warnings == []
    assert rep.axes["x"].phase_margin_deg == pytest.approx(86.4, abs=3.0)


def test_pid_read_as_v_per_um_refused(plants):
    for ax in ("x", "y"):
        rep = check_axis(plants[ax], _pid(PID[ax], "V/um"), axis=ax)
        assert not rep.ok and rep.axes[ax].pole_radius > 1.0
        with pytest.raises(GateError, match=rf"gate refused axis {ax} at 1000 Hz: closed-loop "
                                            r"pole radius [0-9.]+ >= 0.999999999 \(unstable\)"):
            enforce(rep)
    # Z (plant pole at -607 rad/s) happens to stay stable sampled at 1 kHz
    rep = check_axis(plants["z"], _pid(PID["z"], "V/um"), axis="z")
    assert rep.ok and rep.axes["z"].phase_margin_deg == pytest.approx(36.9, abs=2.0)
    cc = check_cross_coupled(plants, {ax: _pid(PID[ax], "V/um") for ax in AXES},
                             _pid(CC, "V/um"), _tangents_inclined_circle())
    assert not cc.ok and cc.pole_radius > 1.0
    with pytest.raises(GateError, match="cross-coupled loop at 1000 Hz"):
        enforce(cc)


def test_pid_read_as_v_per_mm_stable_but_y_z_poorly_damped(plants):
    """Stable on all axes; Y (PM ~3 deg) and Z (~26 deg) fail the default 30 deg margin."""
    pm = {}
    for ax in AXES:
        rep = check_axis(plants[ax], _pid(PID[ax], "V/mm"), axis=ax)
        assert rep.axes[ax].pole_radius < 1.0
        pm[ax] = rep.axes[ax].phase_margin_deg
        assert rep.ok == (ax == "x")
        assert enforce(check_axis(plants[ax], _pid(PID[ax], "V/mm"), STABILITY_ONLY, ax)).ok
    assert pm["x"] == pytest.approx(89.7, abs=1.0)
    assert pm["y"] == pytest.approx(2.9, abs=1.0)
    assert pm["z"] == pytest.approx(25.7, abs=1.0)


def test_cross_coupled_v_per_mm_stable(plants):
    axis = {ax: _pid(PID[ax], "V/mm") for ax in AXES}
    cc = _pid(CC, "V/mm")
    rep = check_cross_coupled(plants, axis, cc, _tangents_inclined_circle())
    assert rep.pole_radius < 1.0 - 1e-7
    assert not rep.ok and any("axis y (cross-coupled)" in r for r in rep.reasons)
    rep = enforce(check_cross_coupled(plants, axis, cc, _tangents_inclined_circle(),
                                      STABILITY_ONLY))
    assert set(rep.axes) == set(AXES)
    assert len(rep.summary().splitlines()) == 3


def test_cross_coupled_decouples_along_an_axis(plants):
    """Tangent along x: x sees K_x alone, y and z see K_axis + K_cc (summed PID gains)."""
    axis = {ax: _pid(PID[ax], "V/mm") for ax in AXES}
    rep = check_cross_coupled(plants, axis, _pid(CC, "V/mm"), np.array([[2.0, 0.0, 0.0]]),
                              STABILITY_ONLY)
    radii = []
    for ax in AXES:
        g = PID[ax] if ax == "x" else tuple(a + b for a, b in zip(PID[ax][:3], CC[:3])) + (100.0,)
        single = check_axis(plants[ax], _pid(g, "V/mm"), STABILITY_ONLY, ax)
        radii.append(single.pole_radius)
        for name in ("phase_margin_deg", "crossover_rad_s"):
            assert getattr(rep.axes[ax], name) == pytest.approx(
                getattr(single.axes[ax], name), rel=1e-6)
    assert rep.pole_radius == pytest.approx(max(radii), rel=1e-9)


def test_analytic_integrator_loop():
    """G = 1/s (ZOH: T/(z-1)), K = k: pole 1 - kT, GM 20 log10(2/kT), PM 90 - asin(kT/2)."""
    g = modal_from_tf([1.0], [1.0, 0.0]).discretize(DT, "zoh")
    for kt in (0.5, 2.5):
        k = modal_from_tf([kt / DT], [1.0]).discretize(DT, "zoh")
        rep = check_axis(g, k, axis="x")
        assert rep.pole_radius == pytest.approx(abs(1.0 - kt), rel=1e-12)
        if kt < 2:
            f = rep.axes["x"]
            assert rep.ok
            assert f.gain_margin_db == pytest.approx(20 * math.log10(2 / kt), rel=1e-9)
            assert f.phase_margin_deg == pytest.approx(
                90.0 - math.degrees(math.asin(kt / 2)), abs=1e-6)
            assert f.crossover_rad_s == pytest.approx(2 / DT * math.asin(kt / 2), rel=1e-9)
        else:
            with pytest.raises(GateError, match="pole radius 1.5 >= .* \\(unstable\\)"):
                enforce(rep)


def test_gain_margin_threshold():
    g = modal_from_tf([1.0], [1.0, 0.0]).discretize(DT, "zoh")
    k = modal_from_tf([1.2 / DT], [1.0]).discretize(DT, "zoh")  # GM 4.4 dB
    rep = check_axis(g, k, axis="z")
    assert not rep.ok
    with pytest.raises(GateError, match=r"axis z at 1000 Hz: gain margin 4.44 dB < 6 dB"):
        enforce(rep)


def test_mismatched_periods_rejected(plants, hinf):
    ctrl = LtiAxisController(hinf["x"], 2000.0).discrete
    with pytest.raises(ValueError, match="dt"):
        check_axis(plants["x"], ctrl)
