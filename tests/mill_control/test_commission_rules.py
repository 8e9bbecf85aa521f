"""The holding law's ladder and the H-infinity design rule of commissioning."""

from __future__ import annotations

import numpy as np
import pytest

from mill_control.design_rule import (
    DesignRule,
    crossover_candidates,
    crossover_limits,
    design_plant,
    design_weights,
    lightly_damped_modes,
    sample_plants,
    synthesis_plant,
)
from mill_control.holding import HoldRule, HoldSearch, StepFigures, step_figures
from mill_control.synthesis import synthesize


def test_step_figures():
    y = np.concatenate([np.linspace(0, 1.2, 50), np.full(200, 0.9)]) * 20e-6
    f = step_figures(y, 20e-6, np.array([0.1, -0.3]))
    assert f.reached == pytest.approx(0.9) and f.overshoot == pytest.approx(0.2)
    assert f.peak_v == 0.3


def test_the_ladder_raises_until_the_axis_follows():
    s = HoldSearch(HoldRule())
    for reached in (0.05, 0.15, 0.4):
        s.judge(StepFigures(reached, 0.0, 0.001))
    assert not s.done and s.gain == pytest.approx(1.0 * np.sqrt(10) ** 3)
    s.judge(StepFigures(0.7, 0.05, 0.01))
    assert s.accepted == pytest.approx(np.sqrt(10) ** 3)


def test_the_ladder_backs_off_an_overshoot_and_fails_on_its_first_rung():
    s = HoldSearch(HoldRule())
    s.judge(StepFigures(0.1, 0.0, 0.001))
    s.judge(StepFigures(0.3, 0.4, 0.001))  # overshoots 40 %: the rung before
    assert s.accepted == pytest.approx(1.0)
    first = HoldSearch(HoldRule())
    first.judge(StepFigures(0.9, 0.5, 0.001))
    assert first.failed is not None and "already overshoots" in first.failed
    slow = HoldSearch(HoldRule(rungs=2))
    slow.judge(StepFigures(0.1, 0.0, 0.0))
    slow.judge(StepFigures(0.1, 0.0, 0.0))
    assert slow.failed is not None and "no gain up to" in slow.failed


def test_crossover_limits_and_candidates():
    lim = crossover_limits(lambda w: 5e-2 / w, 1000.0, 0, 785.0, 3e-9, 10.0)
    assert lim["delay"] == pytest.approx(np.radians(15) / 0.5e-3)
    assert lim["band"] == pytest.approx(785.0 / 3) and lim["noise"] > 1000
    cands = list(crossover_candidates(lim, [300.0]))  # a mode at 300: not in [150, 600]
    assert cands[0] == pytest.approx(150.0) and cands[1] == pytest.approx(120.0)
    assert min(cands) >= DesignRule().min_crossover_rad_s
    noisy = crossover_limits(lambda w: 5e-2 / w, 1000.0, 0, 785.0, 1e-4, 10.0)
    assert noisy["noise"] == pytest.approx(250.0, rel=0.03)  # 1e-4 m / |G| = 0.5 V there


def test_design_plant_moves_the_undetermined_poles_only():
    num, den = design_plant([5.7e-2, 1.4e-3], np.poly([-0.2164, -2e-7]), 0.39)
    assert sorted(np.roots(den).real) == pytest.approx([-0.2164, -0.039])
    assert list(num) == [5.7e-2, 1.4e-3]


def test_synthesis_plant_damps_a_mode_inside_the_band_only():
    den = np.polymul([1, 0.2], [1, 2 * 0.03 * 50, 2500])
    assert lightly_damped_modes(np.roots(den), 0.2) == [pytest.approx(50.0)]
    num, new = synthesis_plant([1.0], den, 250.0)
    mode = [p for p in np.roots(new) if p.imag > 0][0]
    assert abs(mode) == pytest.approx(50.0) and -mode.real / abs(mode) == pytest.approx(0.2)
    assert num[-1] / new[-1] == pytest.approx(1.0 / den[-1])  # the DC gain kept
    kept_num, kept = synthesis_plant([1.0], den, 80.0)  # the mode near the crossover: kept
    assert np.allclose(kept, den) and np.allclose(kept_num, [1.0])


def test_sampled_plants_are_stable_and_spread_as_stated():
    rng = np.random.default_rng(0)
    den = np.poly([-0.8 + 2.7j, -0.8 - 2.7j, -0.05])
    samples = sample_plants([0.5, 0.01], den, [], [], 10.0, 200, rng)
    assert len(samples) == 200
    poles = np.array([np.roots(d) for _, d in samples])
    assert np.all(poles.real < 0)
    wn = np.abs(poles[:, 0])
    assert np.std(wn) / np.mean(wn) == pytest.approx(0.02 * np.sqrt(2) / np.sqrt(2), rel=0.3)


def test_design_plant_drops_an_undamped_pair_far_above_the_band():
    """An output-error fit of stick-slip data: an undamped pair at 6.1e5 rad/s on Z."""
    num = [3480663142.4449453]
    den = [1.0, 1.1545067978638623, 372020077751.7529, 429499708700.6418, 1804373659635.2932]
    n, d = design_plant(num, den, 1.18, 785.8)
    assert len(d) == 3 and max(abs(np.roots(d))) == pytest.approx(2.2, rel=0.05)
    assert np.polyval(n, 0) / np.polyval(d, 0) == pytest.approx(num[0] / den[-1])
    assert len(design_plant(num, den, 1.18)[1]) == 5  # without the band's top: kept


def test_synthesis_of_a_stick_slip_fit_is_fast_once_its_fast_pair_is_dropped():
    num = [3480663142.4449453]
    den = [1.0, 1.1545067978638623, 372020077751.7529, 429499708700.6418, 1804373659635.2932]
    n, d = synthesis_plant(*design_plant(num, den, 1.18, 785.8), 80.0)
    res = synthesize([c * 1e6 for c in n], list(d), design_weights(80.0, 10.0),
                     gamma_factor=1.01, time_limit_s=10.0)
    assert res.elapsed_s < 5.0 and res.controller.order <= 6


def _mode_y() -> tuple[np.ndarray, np.ndarray]:
    """The shipped Y axis (m/V) in series with a 300 rad/s mode, damping 0.03, unit DC gain."""
    num = np.array([5.48e5, 1.367e4]) * 1e-6 * 300.0 ** 2
    den = np.polymul([1, 1.644, 8.198, 0.06571], [1, 2 * 0.03 * 300, 300.0 ** 2])
    return num, den


def test_the_rule_notches_a_mode_above_its_crossover_robustly():
    """The crossover steps below the mode; the notched loop holds its margins on the model
    and stays stable on every plant drawn around it (the pair's damping moved by a share
    of itself, its frequency by 2 %)."""
    from mill_common.lti import modal_from_tf
    from mill_control.gate import GateThresholds, check_axis
    from mill_control.hinf import LtiAxisController

    num, den = design_plant(*_mode_y(), 0.785, 785.0)
    lim = crossover_limits(lambda w: np.abs(np.polyval(num, 1j * w) / np.polyval(den, 1j * w)),
                           1000.0, 0, 785.0, 0.0, 10.0)
    wc = next(crossover_candidates(lim, lightly_damped_modes(np.roots(den), 0.2)))
    assert wc == pytest.approx(150.0)
    res = synthesize([c * 1e6 for c in synthesis_plant(num, den, wc)[0]],
                     list(synthesis_plant(num, den, wc)[1]), design_weights(wc, 10.0),
                     gamma_factor=1.01)
    k = LtiAxisController(res.controller_si, 1000.0, "tustin").discrete
    th = GateThresholds(min_phase_margin_deg=40.0, min_modulus_margin=0.5)
    assert check_axis(modal_from_tf(num, den).discretize(1e-3, "zoh"), k, th, "y").ok
    rng = np.random.default_rng(0)
    loose = GateThresholds(min_gain_margin_db=0.0, min_phase_margin_deg=-np.inf)
    for nm, dn in sample_plants(num, den, [], [], 10.0, 40, rng):
        rep = check_axis(modal_from_tf(nm, dn).discretize(1e-3, "zoh"), k, loose, "y")
        assert rep.axes["y"].pole_radius < 1.0


def test_a_sampled_lightly_damped_pair_keeps_its_damping_within_a_share_of_itself():
    rng = np.random.default_rng(1)
    mode = -9.0 + 299.86j
    den = np.poly([mode, np.conj(mode), -1.0])
    zeta = []
    for _, d in sample_plants([1.0], den, [], [], 10.0, 200, rng):
        p = max(np.roots(d), key=lambda r: r.imag)
        zeta.append(-p.real / abs(p))
    assert np.mean(zeta) == pytest.approx(0.03, rel=0.02)
    # 2 % of the real part and 2 % of the frequency (a 2 % floor of |p| on the real part
    # would spread the damping by 67 % of itself)
    assert np.std(zeta) / 0.03 == pytest.approx(0.02 * np.sqrt(2), rel=0.3)
