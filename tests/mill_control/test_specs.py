"""Controller specs as scenarios state them, and the per-tick controllers they build."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mill_common.config import ConfigError, parse_yaml
from mill_common.machine import load_machine_model
from mill_control.contour import CrossCoupling
from mill_control.excited import Excited
from mill_control.hinf import LtiAxisController
from mill_control.pid import PidController, PidGains
from mill_control.specs import (
    HOLD_GAINS_V_PER_MM,
    CcPidSpec,
    ExcitationSpec,
    HinfSpec,
    build_axis_controller,
    build_cross_coupling,
    parse_controller,
)

RATE = 1000.0
MACHINE = load_machine_model()


def _parse(text: str):
    return parse_controller(parse_yaml(text, "controller"), RATE, MACHINE)


def test_hinf_defaults_and_builds_one_lti_law_per_axis():
    spec = _parse("type: hinf\n")
    assert spec == HinfSpec(file="published_hinf")
    assert spec.discretization == "tustin" and spec.reduce_above_rad_s is None
    assert not spec.cross_coupled and build_cross_coupling(spec, RATE, 10.0) is None
    for axis in "xyz":
        law = build_axis_controller(spec, axis, RATE, 10.0)
        assert isinstance(law, LtiAxisController)
        u, sat = law.step(0.0, 0.0)
        assert (u, sat) == (0.0, False)


def test_ccpid_gains_are_converted_to_si_and_default_to_the_source_table():
    spec = _parse("type: ccpid\ngain_unit: V/um\naxes:\n  x: {kp: 2, ki: 0.5}\n"
                  "contour: {kd: 0.001}\n")
    assert isinstance(spec, CcPidSpec) and spec.cross_coupled
    assert spec.axes["x"] == PidGains(2e6, 0.5e6, 0.0005e6, 100.0)  # kd, n: the table's
    assert spec.axes["y"] == PidGains(1.5e6, 0.01e6, 0.0005e6, 100.0)
    assert spec.contour == PidGains(0.4e6, 0.005e6, 0.001e6, 100.0)
    assert spec.gain_unit == "V/um" and spec.anti_windup
    assert isinstance(build_axis_controller(spec, "y", RATE, 10.0), PidController)
    assert isinstance(build_cross_coupling(spec, RATE, 10.0), CrossCoupling)


def test_excitation_excites_one_axis_and_holds_the_others():
    spec = _parse("type: excitation\naxis: y\nsignal:\n  f_min_hz: 0.5\n  f_max_hz: 20\n"
                  "  lines: 8\n  repetitions: 2\n")
    assert isinstance(spec, ExcitationSpec) and spec.axis == "y"
    kp, ki, kd, n = HOLD_GAINS_V_PER_MM["y"]
    assert spec.hold["y"] == PidGains.from_unit(kp, ki, kd, n, "V/mm")
    ms = spec.signal
    assert ms.rate_hz == RATE and ms.repetitions == 2 and len(ms.harmonics) == 8
    # lines from f_min to f_max on integer harmonics of the period
    f = np.array(ms.harmonics) * RATE / ms.period_ticks
    assert f[0] == pytest.approx(0.5, rel=1e-9) and f[-1] <= 20.0 + 1e-9
    excited = build_axis_controller(spec, "y", RATE, 10.0)
    held = build_axis_controller(spec, "x", RATE, 10.0)
    assert isinstance(excited, Excited) and isinstance(held, PidController)
    table = ms.table()
    assert [excited.step(0.0)[0] for _ in range(3)] == pytest.approx(table[:3], abs=1e-15)
    assert held.step(0.0) == (0.0, False)


def test_verification_signal_has_the_same_lines_at_scaled_amplitudes():
    base = "type: excitation\naxis: x\nsignal:\n  f_min_hz: 0.5\n  f_max_hz: 20\n  lines: 8\n"
    ident = _parse(base)
    verify = _parse(base + "  kind: verification\n  amplitude_scale: 0.5\n")
    assert verify.signal.harmonics == ident.signal.harmonics
    assert np.allclose(verify.signal.amplitudes_v, 0.5 * np.array(ident.signal.amplitudes_v))
    assert verify.signal.phases_rad != ident.signal.phases_rad


@pytest.mark.parametrize(("text", "message"), [
    ("type: pd\n", "controller.type: 'pd' is not one of"),
    ("type: hinf\nfile: /no/such/file.yaml\n", "controller file not found"),
    ("type: hinf\ndiscretisation: zoh\n", "controller.discretisation: unknown key"),
    ("type: ccpid\naxes:\n  x: {kp: -1}\n", "controller.axes.x.kp: must be >= 0"),
    ("type: ccpid\ngain_unit: V/in\n", "controller.gain_unit: 'V/in' is not one of"),
    ("type: excitation\naxis: x\nsignal:\n  f_min_hz: 0.5\n  f_max_hz: 20\n",
     "controller.signal.lines: required key is missing"),
])
def test_bad_controller_sections_are_refused_with_the_key(text, message):
    with pytest.raises(ConfigError, match=message.replace(".", r"\.")):
        _parse(text)


def test_hold_gains_are_the_documented_low_gain_law():
    """P 0.1 V/mm on every axis, D 0.02 V s/mm on Y (README, commissioning)."""
    assert {a: g[:3] for a, g in HOLD_GAINS_V_PER_MM.items()} == {
        "x": (0.1, 0.0, 0.0), "y": (0.1, 0.0, 0.02), "z": (0.1, 0.0, 0.0)}
    assert all(math.isclose(g[3], 100.0) for g in HOLD_GAINS_V_PER_MM.values())


SIGNALS = """type: excitation
hold: {gain_unit: V/m, x: {kp: 30, kd: 0}, y: {kp: 10, kd: 0}, z: {kp: 300, kd: 0}}
signals:
  period_ticks: 400
  repetitions: 2
  transient_periods: 1
  fade_in_ticks: 200
  x: {harmonics: [1, 4], amplitudes_v: [0.1, 0.2], phases_rad: [0.0, 1.0]}
  z: {harmonics: [3, 6], amplitudes_v: [0.3, 0.1], phases_rad: [0.5, 0.0]}
"""


def test_explicit_signals_excite_several_axes_at_once():
    spec = _parse(SIGNALS)
    assert isinstance(spec, ExcitationSpec) and set(spec.signals) == {"x", "z"}
    assert spec.n_ticks == 1200 and spec.signals["z"].fade_in_ticks == 200
    assert spec.hold["y"] == PidGains(10.0, 0.0, 0.0, 100.0)
    x, y, z = (build_axis_controller(spec, a, RATE, 10.0) for a in "xyz")
    assert isinstance(x, Excited) and isinstance(z, Excited) and isinstance(y, PidController)
    table = spec.signals["z"].table()
    assert [z.step(0.0)[0] for _ in range(300)][-1] == pytest.approx(table[299], abs=1e-15)


@pytest.mark.parametrize(("change", "message"), [
    (("z: {harmonics: [3, 6]", "z: {harmonics: [4, 6]"), "disjoint harmonics"),
    (("signals:", "axis: x\nsignals:"), "either signals or axis and signal"),
    (("amplitudes_v: [0.3, 0.1]", "amplitudes_v: [0.3]"), "expected 2 numbers"),
    (("fade_in_ticks: 200", "fade_in_ticks: 500"), "fade_in_ticks must lie within"),
    (("[1, 4]", "[1, 200]"), "below Nyquist"),
])
def test_bad_signals_are_refused_with_the_key(change, message):
    with pytest.raises(ConfigError, match=message):
        _parse(SIGNALS.replace(*change))
