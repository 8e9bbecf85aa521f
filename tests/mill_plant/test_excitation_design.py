"""Multisines designed from data: probe harmonics, interleaved lines, shaping, fade-in."""

from __future__ import annotations

import numpy as np
import pytest

from mill_common.excitation import (
    Multisine,
    _synth,
    allocate_lines,
    probe_harmonics,
    shape_lines,
)

RATE = 1000.0


def test_probe_harmonics_every_one_then_log_spaced():
    h = probe_harmonics(4000, RATE, 1.0, 700.0, 0.03)
    assert h[:5] == (1, 2, 3, 4, 5)
    gaps = np.diff(h) / np.array(h[:-1])
    assert np.all(gaps[np.array(h[:-1]) > 40] <= 0.03 + 1 / 40) and h[-1] * 2 * np.pi / 4 <= 700


def test_allocated_lines_are_disjoint_and_avoid_the_tones():
    p = 16000
    w0 = 2 * np.pi * RATE / p
    wanted = {a: np.geomspace(w0, 700, 30) for a in "xyz"}
    lines = allocate_lines(wanted, p, RATE, avoid_rad_s=[75.0], round_robin_to=9,
                           first={"x": [w0 * k for k in range(760, 771)]})
    every = [h for hs in lines.values() for h in hs]
    assert len(every) == len(set(every))
    assert lines["x"][:3] == (1, 4, 7) and lines["y"][:3] == (2, 5, 8) and lines["z"][:3] == (
        3, 6, 9)
    assert all(abs(h * w0 - 75.0) > 2 * w0 for h in every)
    assert set(range(760, 771)) <= set(lines["x"])  # around a resonance: every harmonic
    assert all(len(hs) >= 20 for hs in lines.values())  # the lowest requests: round robin


def test_shaped_lines_meet_the_working_range_or_the_command_limit():
    p = 8000
    h = tuple(range(1, 200, 7))
    w = 2 * np.pi * np.array(h) * RATE / p
    g = 5e-2 / (1j * w * (1 + 1j * w / 600.0))  # an integrating axis, m/V
    kp = 30.0
    t, s = g / (1 + kp * g), 1 / (1 + kp * g)
    amp, ph = shape_lines(RATE, p, h, t, s, 1e-3, 5.0)
    y = _synth(p, h, amp * np.abs(t), ph + np.angle(t))
    u = _synth(p, h, amp * np.abs(s), ph + np.angle(s))
    binds = [np.max(np.abs(y)) / 1e-3, max(np.max(np.abs(u)), np.max(np.abs(
        _synth(p, h, amp, ph)))) / 5.0]
    assert max(binds) == pytest.approx(1.0, rel=1e-9)  # one limit is reached, none passed
    pos = amp * np.abs(t)
    assert np.allclose(pos[pos > 0.999 * pos.max()], pos.max())  # equal where not capped
    vamp, vph = shape_lines(RATE, p, h, t, s, 1e-3, 5.0, verification_scale=0.7)
    assert np.allclose(vamp, 0.7 * amp)
    yv = _synth(p, h, vamp * np.abs(t), vph + np.angle(t))
    assert np.max(np.abs(yv)) == pytest.approx(0.7 * np.max(np.abs(y)), rel=1e-9)  # reversed


def test_fade_in_rises_over_the_first_ticks_then_is_periodic():
    ms = Multisine(RATE, 100, (3, 7), (1.0, 0.5), (0.2, 1.0), 2, 1, 60)
    x = ms.table()
    plain = Multisine(RATE, 100, (3, 7), (1.0, 0.5), (0.2, 1.0), 2, 1).table()
    assert x[0] == 0.0 and np.all(np.abs(x[:60]) <= np.abs(plain[:60]) + 1e-15)
    assert np.array_equal(x[100:], plain[100:]) and np.array_equal(x[100:200], x[200:300])
    with pytest.raises(ValueError, match="fade_in_ticks"):
        Multisine(RATE, 100, (3,), (1.0,), (0.0,), 2, 1, 101)
