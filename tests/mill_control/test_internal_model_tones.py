"""Internal models at several fundamentals (tones that are not harmonics of one another) and
the resonators' anti-windup under a clamp that holds (`harmonic_anti_windup`)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mill_common.config import ConfigError
from mill_common.machine import load_machine_model
from mill_control.hinf import load_controller_file, shipped_controller_path
from mill_control.internal_model import PlugInController, clamped_radius, design_bank
from mill_control.specs import build_axis_controller, parse_controller_text

RATE = 1000.0
MACHINE = load_machine_model()
HINF = load_controller_file(shipped_controller_path("published_hinf"))
TWO = [(50.0, 60e-6), (130.0, 30e-6)]  # rad/s, m


def _axis(axis: str):
    return MACHINE.axes[axis].discrete(RATE), HINF[axis].discretize(1.0 / RATE, "tustin")


def _steady_rms_um(law: PlugInController, plant, tones, seconds: float = 4.0) -> float:
    """RMS error (um) over the last second of the loop held at 0 under `tones` added to
    the plant's output."""
    ps = plant.stepper()
    n = int(seconds * RATE)
    err = np.empty(n)
    for k in range(n):
        t = k / RATE
        y = ps.output(0.0) + sum(a * math.sin(w * t) for w, a in tones)
        u, _ = law.step(-y)
        ps.update(u)
        err[k] = y
    return float(np.sqrt(np.mean(err[-int(RATE):] ** 2))) * 1e6


def test_two_fundamentals_cancel_both_tones():
    """50 and 130 rad/s (130 is no harmonic of 50): resonators at both fundamentals leave
    nothing of either tone; one fundamental leaves the other tone through the loop's
    sensitivity there."""
    plant, k = _axis("x")
    both = PlugInController(k, design_bank(plant, k, 50.0, (0, 1), 0.05, 0.01, 30.0,
                                           also=[(130.0, (1,))]), 10.0)
    one = PlugInController(k, design_bank(plant, k, 50.0, (0, 1), 0.05, 0.01, 30.0), 10.0)
    assert _steady_rms_um(both, plant, TWO) < 0.01
    w = np.array([130.0])
    s130 = abs(1.0 / (1.0 + complex(one.discrete.freqresp(w)[0] * plant.freqresp(w)[0])))
    assert _steady_rms_um(one, plant, TWO) == pytest.approx(30.0 * s130 / math.sqrt(2),
                                                            rel=0.05)
    poles = np.angle(both.discrete.poles())
    for w in (50.0, 130.0):  # a resonator pole on the unit circle at each fundamental
        assert np.min(np.abs(np.abs(poles) - w / RATE)) < 1e-9


def _im(body: str):
    text = f"type: hinf\nanti_windup: true\ninternal_model: {{{body}}}\n"
    return parse_controller_text(text, None, RATE)[1]


def test_a_list_of_frequencies_and_harmonics_per_fundamental():
    shared = _im("frequency_rad_s: [50, 130], harmonics: {x: [0, 1], y: [0, 1], z: [1]}")
    im = shared.internal_model
    assert im.frequencies_rad_s == (50.0, 130.0)
    assert im.harmonics == {"x": (0, 1), "y": (0, 1), "z": (1,)}
    assert im.further("x") == ((130.0, (1,)),)  # integral action once, with the first
    spec = _im("frequency_rad_s: [50, 130], harmonics: {x: [[0, 1, 2], [1]], y: [[0], [1]], "
               "z: [[0, 1], []]}")
    own = spec.internal_model
    assert own.harmonics["x"] == (0, 1, 2) and own.further("y") == ((130.0, (1,)),)
    assert own.further("z") == ()
    law = build_axis_controller(spec, "x", RATE, 10.0, MACHINE)
    assert sorted(h for h, *_ in law._terms) == [0, 1, 1, 2]
    single = _im("frequency_rad_s: 75, harmonics: {x: [0, 1]}").internal_model
    assert single.also == () and single.frequencies_rad_s == (75.0,)
    assert single.harmonic_anti_windup == "gradient"


@pytest.mark.parametrize("body, message", [
    ("frequency_rad_s: [50, 50]", "the fundamentals must be distinct"),
    ("frequency_rad_s: [50, -1]", "frequency_rad_s[1]: must be > 0"),
    ("frequency_rad_s: []", "expected at least one frequency"),
    ("frequency_rad_s: [50, 130], harmonics: {x: [[0, 1]]}", "one list of harmonics per "
     "fundamental (2), got 1"),
    ("frequency_rad_s: [50, 130], harmonics: {x: [[0, 1], [0, 1]]}", "integral action (0) "
     "goes with the first fundamental"),
    ("frequency_rad_s: [50, 100], harmonics: {x: [0, 1, 2]}", "two resonators at one "
     "frequency"),
    ("frequency_rad_s: [50, 130], adaptive: {min_frequency_rad_s: 40, "
     "max_frequency_rad_s: 140}", "tracks one fundamental, not 2"),
    ("frequency_rad_s: 75, harmonic_anti_windup: freeze", "is not one of: gradient, "
     "conditioning, auto"),
])
def test_bad_internal_models_are_refused_in_one_line(body, message):
    with pytest.raises(ConfigError) as exc:
        _im(body)
    assert message in str(exc.value) and "\n" not in str(exc.value)


def _clamped_peaks(law: PlugInController, ticks: int) -> tuple[float, float]:
    """The largest resonator state (m) in the first and the second half of `ticks` while a
    constant 1 mm error holds the clamp."""
    peaks = [0.0, 0.0]
    for i in range(ticks):
        law.step(1e-3 + 50e-6 * math.sin(0.04 * i))
        peaks[2 * i // ticks] = max(peaks[2 * i // ticks], max(abs(x) for x in law._x))
    return peaks[0], peaks[1]


def test_auto_anti_windup_conditions_where_the_gradient_runs_away():
    """Y at 40 rad/s: its gradient resonators grow under a clamp that holds (the loop
    through K's feedthrough has radius 1.018); `auto` conditions them (radius 0.994) and
    their state stays bounded; on X, where the gradient contracts, `auto` keeps it."""
    plant, k = _axis("y")
    grad = design_bank(plant, k, 40.0, (0, 1), 0.05, 0.01, 30.0)
    auto = design_bank(plant, k, 40.0, (0, 1), 0.05, 0.01, 30.0, harmonic_anti_windup="auto")
    assert clamped_radius(grad.terms, k) == pytest.approx(1.018, abs=1e-3)
    assert clamped_radius(auto.terms, k) == pytest.approx(0.994, abs=1e-3)
    first, second = _clamped_peaks(PlugInController(k, grad, 10.0), 2000)
    assert second > 1.0 and second > 100 * first  # metres: the runaway
    first, second = _clamped_peaks(PlugInController(k, auto, 10.0), 2000)
    assert second < 0.01 and second <= 1.01 * first  # settled, bounded
    px, kx = _axis("x")
    gx = design_bank(px, kx, 40.0, (0, 1), 0.05, 0.01, 30.0)
    ax = design_bank(px, kx, 40.0, (0, 1), 0.05, 0.01, 30.0, harmonic_anti_windup="auto")
    assert clamped_radius(gx.terms, kx) < 1.0 and ax.terms == gx.terms
