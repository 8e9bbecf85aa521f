"""Tests for the multisine excitation design (mill_common.excitation)."""

import numpy as np
import pytest

from mill_common.excitation import (
    Multisine,
    design_multisine,
    schroeder_phases,
    shape_for_position,
    verification_of,
)
from mill_common.lti import modal_from_tf

GX = modal_from_tf([5.693e4 * 1e-6, 1389 * 1e-6], [1, 0.2268, 0.002058])  # m/V
GZ = modal_from_tf([3.556e5 * 1e-6, 5.468e6 * 1e-6], [1, 607.5, 344, 2643])


def _predicted_position(ms: Multisine, plant, kp: float) -> np.ndarray:
    """Steady-state closed-loop position over one period, summed line by line (m)."""
    g = plant.freqresp(ms.frequencies_rad_s)
    t = g / (1 + kp * g)
    k = np.arange(ms.period_ticks)
    y = np.zeros(len(k))
    for h, a, ph, ti in zip(ms.harmonics, ms.amplitudes_v, ms.phases_rad, t):
        y += abs(ti) * a * np.sin(2 * np.pi * h * k / ms.period_ticks + ph + np.angle(ti))
    return y


def test_design_log_spaced_integer_harmonics():
    ms = design_multisine(200, 0.05, 5, 20, amplitudes_v=0.01)
    assert ms.period_ticks == 4000 and ms.period_s == pytest.approx(20.0)
    h = np.array(ms.harmonics)
    assert h[0] == 1 and h[-1] == 100 and np.all(np.diff(h) > 0)
    steps = np.diff(np.log(h[h >= 11]))  # log spaced where the grid allows (about 0.24)
    assert np.all((steps > 0.2) & (steps < 0.3))
    assert ms.frequencies_hz == pytest.approx(h * 0.05)
    assert ms.frequencies_rad_s == pytest.approx(2 * np.pi * h * 0.05)
    assert ms.n_ticks == 4000 * (1 + 5) and ms.repetitions == 5
    assert ms.amplitudes_v == (0.01,) * 20


def test_design_crowded_grid_stays_distinct():
    ms = design_multisine(100, 1, 10, 10, amplitudes_v=1.0)  # harmonics 1..10: all of them
    assert ms.harmonics == tuple(range(1, 11))
    with pytest.raises(ValueError, match="11 lines do not fit"):
        design_multisine(100, 1, 10, 11, amplitudes_v=1.0)


def test_value_is_a_pure_periodic_function_of_k():
    ms = design_multisine(1000, 0.5, 200, 15, amplitudes_v=np.linspace(0.1, 1, 15))
    p = ms.period_ticks
    tab = ms.table()
    assert len(tab) == ms.n_ticks
    assert np.array_equal(ms.table(10), tab[:10])
    for k in (0, 1, 17, p - 1, p, 3 * p + 5):
        assert ms.value(k) == tab[k]
    assert np.array_equal(tab[:p], tab[p:2 * p])
    assert np.array_equal(tab[:p], tab[-p:])
    # the spectrum has exactly the designed lines and amplitudes
    spec = np.fft.rfft(tab[:p]) * 2 / p
    assert np.abs(spec[list(ms.harmonics)]) == pytest.approx(ms.amplitudes_v, rel=1e-9)
    others = np.delete(np.abs(spec), list(ms.harmonics))
    assert others.max() < 1e-12


def test_schroeder_phases_lower_the_crest_factor():
    ms = design_multisine(1000, 1, 40, 40, amplitudes_v=1.0)  # 40 consecutive lines
    flat = Multisine(ms.rate_hz, ms.period_ticks, ms.harmonics, ms.amplitudes_v, (0.0,) * 40)
    assert ms.crest_factor < 2.0 < 0.5 * flat.crest_factor
    # equal amplitudes: phi_k = -pi k (k - 1) / N, k = 1..N
    k = np.arange(1, 4)
    assert np.exp(1j * schroeder_phases([1, 1, 1])) == pytest.approx(
        np.exp(-1j * np.pi * k * (k - 1) / 3))


def test_multisine_validation():
    with pytest.raises(ValueError, match="below Nyquist"):
        Multisine(100.0, 100, (50,), (1.0,), (0.0,))
    with pytest.raises(ValueError, match="distinct"):
        Multisine(100.0, 100, (3, 3), (1.0, 1.0), (0.0, 0.0))
    with pytest.raises(ValueError, match="2 harmonics but 1 amplitudes"):
        Multisine(100.0, 100, (3, 4), (1.0,), (0.0, 0.0))
    with pytest.raises(ValueError, match="f_min < f_max < rate/2"):
        design_multisine(200, 0.05, 100, 10, amplitudes_v=1.0)
    with pytest.raises(ValueError, match="whole number of ticks"):
        design_multisine(200, 0.05, 5, 10, period_s=20.0012, amplitudes_v=1.0)
    with pytest.raises(ValueError, match="give amplitudes_v"):
        design_multisine(200, 0.05, 5, 10)


def test_shape_gives_the_requested_position_per_line():
    ms = design_multisine(200, 0.05, 5, 20, repetitions=3, position_amplitude_m=20e-6,
                          plant=GX, kp_v_per_m=100)
    g = GX.freqresp(ms.frequencies_rad_s)
    t = g / (1 + 100 * g)
    assert np.abs(t) * np.array(ms.amplitudes_v) == pytest.approx(np.full(20, 20e-6), rel=1e-9)
    y = _predicted_position(ms, GX, 100)
    assert np.max(np.abs(y)) < 2e-3  # no scaling needed
    assert np.max(np.abs(y)) / np.sqrt(np.mean(y * y)) < 3.5  # low position crest factor


def test_shape_scales_down_to_the_working_range():
    ms = design_multisine(200, 0.05, 5, 20, position_amplitude_m=1e-3, plant=GX,
                          kp_v_per_m=100, working_range_m=1.5e-3)
    y = _predicted_position(ms, GX, 100)
    assert np.max(np.abs(y)) == pytest.approx(1.5e-3, rel=1e-9)


def test_shape_respects_the_command_limit():
    # Z up to 200 Hz at 20 um per line would need about 100 V on the top line.
    ms = design_multisine(1000, 0.1, 200, 25, position_amplitude_m=20e-6, plant=GZ,
                          kp_v_per_m=100, command_limit_v=10.0)
    g = GZ.freqresp(ms.frequencies_rad_s)
    e = ms.table(ms.period_ticks)
    spec = np.fft.rfft(e)
    spec_u = np.zeros_like(spec)
    spec_u[list(ms.harmonics)] = spec[list(ms.harmonics)] / (1 + 100 * g)  # u = e / (1 + kp G)
    u = np.fft.irfft(spec_u, n=len(e))
    assert max(np.abs(e).max(), np.abs(u).max()) == pytest.approx(10.0, rel=1e-6)
    amp_y = np.abs(g / (1 + 100 * g)) * np.array(ms.amplitudes_v)
    assert np.ptp(amp_y) < 1e-12 and amp_y[0] < 20e-6  # flat, scaled down


def test_shape_refuses_impossible_requests():
    base = design_multisine(200, 0.05, 5, 20, amplitudes_v=1.0)
    with pytest.raises(ValueError, match="not stable"):
        shape_for_position(base, GX, -100.0)
    with pytest.raises(ValueError, match=r"cannot excite 20 lines.*below the 20 nm minimum"):
        shape_for_position(base, GX, 100.0, working_range_m=1e-7, position_amplitude_m=1e-6)
    with pytest.raises(ValueError, match="runs at 100 Hz"):
        shape_for_position(base, GX.discretize(0.01, "zoh"), 100.0)
    with pytest.raises(ValueError, match="not stable"):  # stable continuous, not at 200 Hz
        shape_for_position(base, GX.discretize(0.005, "zoh"), 1e4)


def test_shape_with_the_sampled_plant():
    gd = GZ.discretize(1e-3, "zoh")
    a_y = np.geomspace(1e-6, 3e-8, 25)  # per line: less at the top, where volts are dear
    ms = design_multisine(1000, 0.1, 200, 25, position_amplitude_m=a_y, plant=gd,
                          kp_v_per_m=100)
    g = gd.freqresp(ms.frequencies_rad_s)
    amp_y = np.abs(g / (1 + 100 * g)) * np.array(ms.amplitudes_v)
    assert amp_y == pytest.approx(a_y, rel=1e-9)


def test_verification_signal_same_lines_other_amplitudes_and_phases():
    ms = design_multisine(200, 0.05, 5, 20, position_amplitude_m=20e-6, plant=GX,
                          kp_v_per_m=100)
    for seed in (None, 3):
        v = verification_of(ms, phase_seed=seed)
        assert v.harmonics == ms.harmonics and v.period_ticks == ms.period_ticks
        assert np.array(v.amplitudes_v) == pytest.approx(0.7 * np.array(ms.amplitudes_v))
        assert not np.allclose(v.phases_rad, ms.phases_rad)
        assert not np.allclose(v.table(ms.period_ticks), 0.7 * ms.table(ms.period_ticks))
    # negated phases: the time-reversed waveform, same crest factor
    assert verification_of(ms).crest_factor == pytest.approx(ms.crest_factor, rel=1e-6)
