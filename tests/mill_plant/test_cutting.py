"""The cutting load (mill_plant.cutting): tooth passing, minimum chip thickness and
ploughing, force directions, the force-to-volts factor, aliasing at the control rate."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from mill_common.config import parse_yaml
from mill_plant.cutting import Cutting, InputLoad, cutting_volts, parse_cutting
from mill_plant.disturbance import DisturbanceTable, parse_disturbances

RATE = 1000.0


def _term(**kw) -> Cutting:
    base = dict(flutes=2, kt_n_m2=1500e6, kr_n_m2=600e6, ploughing_n_m=2e3, min_chip_m=0.5e-6,
                force_to_volts_v_per_n=0.1, spindle_axis="x", surface_m=0.0,
                spindle_rpm=None)
    base.update(kw)
    return Cutting(**base)


def _slot(n: int, feed_m_s: float = 4e-3 / 60, depth_m: float = 150e-6):
    """A straight slot along +Y at `depth_m` below the surface X = 0."""
    t = np.arange(n) / RATE
    pos = np.column_stack([np.full(n, -depth_m), feed_m_s * t, np.zeros(n)])
    vel = np.tile([0.0, feed_m_s, 0.0], (n, 1))
    return pos, vel


def test_keys_and_defaults() -> None:
    sec = parse_yaml("{type: cutting, flutes: 4, min_chip_um: 1, spindle_rpm: 20000, "
                     "force_to_volts_v_per_n: 0.05}", "d")
    sec.string("type")
    term = parse_cutting(sec)
    assert (term.flutes, term.min_chip_m, term.spindle_rpm) == (4, pytest.approx(1e-6), 20000)
    assert term.kt_n_m2 == 1500e6 and term.ploughing_n_m == 2e3
    assert term.tooth_rate_hz(35000) == pytest.approx(4 * 35000 / 60)
    (parsed,) = parse_disturbances([parse_yaml("{type: cutting}", "d")])
    assert parsed.force_to_volts_v_per_n == 0.1
    # an input load, not an output disturbance: the position table stays zero
    assert not DisturbanceTable([parsed], RATE, 10, 0).array.any()


def test_ploughing_below_the_minimum_chip_and_a_chip_every_ceil_hmin_over_ft_passes() -> None:
    """At 4 mm/min, 35 krpm, 2 flutes: f_t = 0.0571 um; with h_min 0.5 um a chip forms every
    9th pass, the others plough (radial edge force K_p a)."""
    fine = 100_000.0  # sample finely to see each pass (the model is a function of time)
    n = 20_000
    t = np.arange(n) / fine
    feed = 4e-3 / 60
    pos = np.column_stack([np.full(n, -150e-6), feed * t, np.zeros(n)])
    vel = np.tile([0.0, feed, 0.0], (n, 1))
    v = cutting_volts(_term(ploughing_n_m=0.0), fine, pos, vel, 35000.0)
    force = np.linalg.norm(v, axis=1) / 0.1
    tooth = 2 * 35000 / 60
    passes = np.floor(t * tooth).astype(int)
    loaded = np.unique(passes[force > 1e-9])  # (a pass ends at sin(pi): 1e-15 N)
    gaps = np.diff(loaded)
    assert set(gaps.tolist()) <= {8, 9}  # ceil(0.5 / 0.0571) = 9, 8 when the excess adds up
    assert np.mean(gaps) == pytest.approx(0.5e-6 / (feed / tooth), rel=0.02)
    # the chip's peak tangential force: K_t a H with H the accumulated feed (about h_min)
    assert force.max() == pytest.approx(math.hypot(1500e6, 600e6) * 150e-6 * 0.5e-6, rel=0.15)
    # ploughing only: the radial edge force K_p a on every engaged pass
    v_p = cutting_volts(_term(kt_n_m2=0.0, kr_n_m2=0.0), fine, pos, vel, 35000.0)
    assert np.linalg.norm(v_p, axis=1).max() / 0.1 == pytest.approx(2e3 * 150e-6, rel=1e-9)


def test_no_load_out_of_the_material_without_feed_or_spindle() -> None:
    pos, vel = _slot(500)
    lifted = pos.copy()
    lifted[:, 0] = 1e-6  # above the surface
    assert not cutting_volts(_term(), RATE, lifted, vel, 35000.0).any()
    assert not cutting_volts(_term(), RATE, pos, 0 * vel, 35000.0).any()  # dwell
    assert not cutting_volts(_term(), RATE, pos, vel, 0.0).any()  # M5
    plunge = np.tile([-1e-3 / 60, 0.0, 0.0], (500, 1))
    assert not cutting_volts(_term(), RATE, pos, plunge, 35000.0).any()  # along the spindle


def test_force_opposes_the_feed_lies_across_the_spindle_and_scales_with_the_factor() -> None:
    pos, vel = _slot(20_000)
    v = cutting_volts(_term(), RATE, pos, vel, 35000.0)
    assert not v[:, 0].any()  # no axial force (spindle along X)
    assert v[:, 1].mean() < 0.0  # against the feed (+Y) on average
    half = cutting_volts(_term(force_to_volts_v_per_n=0.05), RATE, pos, vel, 35000.0)
    assert half == pytest.approx(0.5 * v, abs=1e-15)
    mirrored = cutting_volts(_term(), RATE, pos, vel, -35000.0)  # M4 mirrors the normal
    assert mirrored[:, 2].mean() == pytest.approx(-v[:, 2].mean(), rel=1e-9)


def test_tooth_passing_aliases_at_the_control_rate() -> None:
    """1167 Hz tooth passing sampled at 1 kHz shows up at |1167 - 1000| = 167 Hz."""
    pos, vel = _slot(8192)
    v = cutting_volts(_term(kt_n_m2=0.0, kr_n_m2=0.0), RATE, pos, vel, 35000.0)
    spec = np.abs(np.fft.rfft(v[:, 1] - v[:, 1].mean()))
    f = np.fft.rfftfreq(len(v), 1 / RATE)
    assert f[np.argmax(spec)] == pytest.approx(2 * 35000 / 60 - RATE, abs=0.5)


def test_input_load_rows() -> None:
    load = InputLoad(np.array([[0.1, 0.2, 0.3]]))
    assert load.at(0) == (0.1, 0.2, 0.3)
    assert load.at(5) == (0.0, 0.0, 0.0)


def test_readme_figures_of_the_cutting_load() -> None:
    """The README's tooth-passing frequency, its alias, the feed per tooth at 4 mm/min and
    the mean passes per chip (h_min / f_t), at their printed precision."""
    docs = [Path(__file__).resolve().parents[2] / f
            for f in ("README.md", "docs/user-guide.md", "docs/results.md")]
    readme = " ".join("\n".join(d.read_text() for d in docs).split())
    tooth_hz = 2 * 35000 / 60
    ft_um = 4e3 / 60 / tooth_hz  # um per tooth pass
    assert f"35 krpm with 2 flutes is {tooth_hz:.0f} Hz" in readme
    assert f"|{tooth_hz:.0f} - 1000| = {abs(tooth_hz - RATE):.0f} Hz (tested)" in readme
    assert f"At 4 mm/min the feed per tooth is {ft_um:.3f} um" in readme
    assert f"one chip every {0.5 / ft_um:.2f} passes here" in readme
