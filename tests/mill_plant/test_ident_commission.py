"""The identification pieces commissioning is made of: tones, the FRF of one period out of
steady state, the order from the verification, the coupling ratios."""

from __future__ import annotations

import numpy as np
import pytest

from mill_common.lti import modal_from_tf
from mill_plant.ident_freq_oe import fit_sampled_frf, zoh_freqresp
from mill_plant.ident_frf import fit_percent, frf_with_transient
from mill_plant.ident_mimo import coupling_ratios
from mill_plant.ident_order import order_search, stable_fit
from mill_plant.ident_tones import find_tones, fit_tones, line_columns
from mill_plant.ident_zoh import simulate_zoh

RATE = 1000.0


def _noise(n: int, rms: float, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).normal(0.0, rms, (n, 3))


def test_find_tones_measures_the_tones_and_not_the_noise():
    n = 4000
    t = np.arange(n) / RATE
    y = _noise(n, 0.5e-6, 1)
    y[:, :] += 100e-6 * np.sin(75.0 * t + 0.3)[:, None]
    y[:, 1] += 3e-6 * np.sin(210.0 * t)
    tones = find_tones(y, RATE, 0.05e-6)
    assert [round(tn.frequency_rad_s, 1) for tn in tones] == [75.0, 210.0]
    assert tones[0].frequency_rad_s == pytest.approx(75.0, rel=1e-5)
    assert np.allclose(tones[0].amplitude_m, 100e-6, rtol=1e-3)
    assert tones[1].amplitude_m[1] == pytest.approx(3e-6, rel=0.05)
    assert tones[0].phase_rad[0] == pytest.approx(0.3, abs=1e-3)
    assert find_tones(_noise(n, 0.5e-6, 2), RATE, 0.05e-6) == []


def test_a_tone_is_removed_without_taking_the_excitation_beside_it():
    """A line 2 bins from the tone keeps its amplitude when the tone is fitted beside it."""
    p = 2000
    h = [23]  # 72.3 rad/s, near the 75 rad/s tone
    k = np.arange(p)
    line = 10e-6 * np.sin(2 * np.pi * h[0] * k / p)
    y = line + 100e-6 * np.sin(75.0 * k / RATE)
    _, clean = fit_tones(y, RATE, [75.0], line_columns(p, p, h))
    assert np.max(np.abs(clean - line)) < 1e-12
    _, alone = fit_tones(y, RATE, [75.0])  # without the line's columns: biased
    assert np.max(np.abs(alone - line)) > 1e-7


def test_frf_of_one_period_with_a_transient():
    """A lightly damped plant started from rest: one period's FRF at odd harmonics, the
    transient taken out at the even bins."""
    num, den = [2e-3 * 4.0], [1.0, 0.4, 4.0]  # m/V, a pair at 2 rad/s, damping 0.1
    p = 4000
    h = np.arange(11, 400, 2)
    rng = np.random.default_rng(3)
    k = np.arange(p)
    u = sum(1e-3 * np.sin(2 * np.pi * hh * k / p + rng.uniform(0, 6.3)) for hh in h)
    y = simulate_zoh(num, den, u, RATE)
    w = 2 * np.pi * h * RATE / p
    true = modal_from_tf(num, den).discretize(1 / RATE, "zoh").freqresp(w)
    g, snr = frf_with_transient(u, y, h, degree=2)
    assert np.max(np.abs(g / true - 1)) < 0.002
    assert np.min(snr) > 50
    g1, snr1 = frf_with_transient(u, y, h)  # a straight line: less exact near the mode
    assert np.max(np.abs(g1 / true - 1)) < 0.015 and np.median(np.abs(g1 / true - 1)) < 1e-3
    assert snr1[0] < snr[0]  # and it says so
    naive = np.fft.rfft(y)[h] / np.fft.rfft(u)[h]  # the plain ratio leaks the transient
    assert np.max(np.abs(naive / true - 1)) > 0.05


def _sampled(num, den, w):
    return modal_from_tf(num, den).discretize(1 / RATE, "zoh").freqresp(w)


def test_the_order_is_the_smallest_within_the_tolerance():
    w = np.geomspace(0.4, 700, 30)
    num, den = [5.7e-2, 1.4e-3], [1.0, 0.2268, 0.002058]  # the shipped X (2 poles, 1 zero)
    g = _sampled(num, den, w)
    rng = np.random.default_rng(0)
    noisy = g * (1 + 1e-4 * (rng.normal(size=len(w)) + 1j * rng.normal(size=len(w))))
    s = order_search(w, noisy, g, 1 / RATE)
    assert (s.chosen.n_poles, s.chosen.n_zeros) == (2, 1)
    assert s.chosen.fit_val_freq_percent >= s.best_percent - s.tolerance
    assert all(c.fit_val_freq_percent < s.best_percent - s.tolerance
               for c in s.candidates if (c.n_poles, c.n_zeros) < (2, 1))
    assert {(c.n_poles, c.n_zeros) for c in s.candidates} >= {(6, 5), (1, 0)}


def test_a_slow_pole_zero_pair_below_the_lines_is_kept():
    """The shipped X's poles times 0.7 (a pole at 0.152 rad/s in the band, a pole at 0.0066
    and a zero at 0.017 rad/s below the lowest line at 0.39): the pair is kept and the
    in-band pole is where it is, not moved to take the pair's phase at the low lines."""
    num, den = [5.1806e-2, 8.848e-4], [1.0, 0.15876, 1.00842e-3]
    w = np.geomspace(0.3927, 785.4, 24)
    g = _sampled(num, den, w)
    rng = np.random.default_rng(1)
    noisy = g * (1 + 5e-5 * (rng.normal(size=len(w)) + 1j * rng.normal(size=len(w))))
    s = order_search(w, noisy, g, 1 / RATE)
    assert (s.chosen.n_poles, s.chosen.n_zeros) == (2, 1)
    poles = np.roots(s.chosen.den)
    assert np.min(np.abs(poles + 0.15213)) / 0.15213 < 0.01  # the Levy fit alone: 3.7 %
    assert s.chosen.fit_val_freq_percent > 99.98


def test_the_sampled_fit_is_the_exact_zoh_response():
    """fit_sampled_frf recovers a plant from its exact sampled FRF up to 0.7 x Nyquist,
    where G(jw) e^{-jwT/2} is 2.6 % off; zoh_freqresp is the exact ZOH response."""
    num, den = [5.1806e-2, 8.848e-4], [1.0, 0.15876, 1.00842e-3]
    w = np.geomspace(0.3927, 2200.0, 30)
    g = _sampled(num, den, w)
    assert np.max(np.abs(zoh_freqresp(np.array(num), np.array(den), w, 1 / RATE) / g - 1)) < 1e-9
    n0, d0 = stable_fit(w, g * np.exp(0.5j * w / RATE), 2, 1)
    n1, d1 = fit_sampled_frf(w, g, n0, d0, 1 / RATE)
    assert np.max(np.abs(np.sort(np.roots(d1)) / np.sort(np.roots(den)) - 1)) < 1e-4
    assert np.max(np.abs(zoh_freqresp(n1, d1, w, 1 / RATE) / g - 1)) < 1e-6
    assert np.max(np.abs(np.sort(np.roots(d0)) / np.sort(np.roots(den)) - 1)) > 0.01


def test_a_lightly_damped_mode_is_kept():
    """A mode at 300 rad/s (damping 0.03) on the X axis, lines gathered around it."""
    wm, z = 300.0, 0.03
    num = np.array([5.7e-2, 1.4e-3]) * wm ** 2
    den = np.polymul([1.0, 0.2268, 0.002058], [1.0, 2 * z * wm, wm ** 2])
    w = np.sort(np.concatenate([np.geomspace(0.4, 700, 30), np.linspace(260, 340, 20)]))
    g = _sampled(num, den, w)
    s = order_search(w, g, g, 1 / RATE)
    assert s.chosen.n_poles == 4
    poles = np.roots(s.chosen.den)
    mode = poles[np.argmax(poles.imag)]
    assert abs(mode) == pytest.approx(wm, rel=0.01) and -mode.real / abs(mode) == (
        pytest.approx(z, rel=0.05))


def test_stable_fit_is_the_nearest_stable_model_not_a_reflection():
    """An undetermined slow pole that Levy/SK puts at +0.0129 rad/s (as on X under a
    40 rad/s tone): the stable fit moves it to about 0 and keeps the phase at the lowest
    lines (> 99.9 %), where reflecting it to -0.0129 costs six points."""
    w = np.geomspace(0.4, 700, 30)
    num, den = 5.7e-2 * np.poly([-0.00366]), np.poly([-0.219, 0.0129])
    g = np.polyval(num, 1j * w) / np.polyval(den, 1j * w)
    n, d = stable_fit(w, g, 2, 1)
    assert np.all(np.roots(d).real < 0) and np.max(np.roots(d).real) > -1e-3
    model = np.polyval(n, 1j * w) / np.polyval(d, 1j * w)
    reflected = np.polyval(num, 1j * w) / np.polyval(np.poly([-0.219, -0.0129]), 1j * w)
    assert fit_percent(g, model) > 99.9 and fit_percent(g, reflected) < 95.0
    # a pole at +5 has no stable likeness; the stable fit still beats the reflection
    w = np.geomspace(1, 100, 20)
    g = 1.0 / (1j * w - 5.0)
    n, d = stable_fit(w, g, 1, 0)
    assert np.all(np.roots(d).real < 0)
    assert fit_percent(g, np.polyval(n, 1j * w) / np.polyval(d, 1j * w)) > fit_percent(
        g, 1.0 / (1j * w + 5.0)) + 50


def test_coupling_ratios_are_peak_gain_ratios():
    frf = {("x", "x"): np.array([2.0, 4.0]), ("y", "x"): np.array([0.1, 0.3]),
           ("z", "x"): np.array([0.0, 0.0]), ("y", "y"): np.array([1.0]),
           ("x", "y"): np.array([0.5]), ("z", "y"): np.array([0.2])}
    r = coupling_ratios(frf)
    assert r[0][0] == 1.0 and r[1][0] == pytest.approx(0.3 / 4.0) and r[2][0] == 0.0
    assert r[0][1] == pytest.approx(0.5) and np.isnan(r[0][2])
