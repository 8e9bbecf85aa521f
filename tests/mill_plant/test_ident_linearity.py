"""Identification where the response depends on the amplitude: the lines that agree at two
amplitudes, the order within the distortion left, the frequency-domain fit kept where the
output-error refinement fits the linear lines worse (stick-slip friction)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from mill_common.machine import Friction, load_machine_model
from mill_plant.ident_frf import frf_at_lines, periodic_average
from mill_plant.ident_linearity import (
    MIN_LINEAR_LINES,
    choose_order,
    linear_lines,
    refit_if_nonlinear,
    relative_error,
)
from mill_plant.ident_order import order_search
from mill_plant.identification import Record, identify
from mill_plant.sim import AxisPlant

RATE = 1000.0
P = 4000  # ticks: a 4 s period, lowest line 1.57 rad/s
KP = 1000.0  # V/m, the holding law commissioning finds for Z


def _tf(num, den, w):
    return np.polyval(num, 1j * w) / np.polyval(den, 1j * w)


def test_linear_lines_marks_the_lines_that_move_with_the_amplitude():
    w = np.geomspace(1.0, 500.0, 20)
    g = _tf([1.0], [1.0, 0.5, 4.0], w)
    assert linear_lines(g, g.copy()).all()
    moved = g.copy()
    moved[:3] *= 0.9  # the resonance's lines: 10 % lower at the smaller amplitude
    moved[10] *= 1.02  # within 3 %: linear
    ok = linear_lines(g, moved)
    assert list(np.nonzero(~ok)[0]) == [0, 1, 2]
    # a noisy line is judged against its noise, not the 3 %
    var = np.zeros(len(w))
    var[1] = (0.1 * abs(g[1])) ** 2
    assert list(np.nonzero(~linear_lines(g, moved, var, var))[0]) == [0, 2]
    # too few linear lines to judge by: every line
    assert linear_lines(g, 0.5 * g).all()
    few = g.copy()
    few[MIN_LINEAR_LINES - 1:] *= 0.5
    assert linear_lines(g, few).all()


def test_choose_order_takes_the_smallest_model_within_the_distortion():
    """A 3-pole, 1-zero plant measured with 1.5 % of distortion per line: the order search
    scored by eq. 2.2 prefers a larger model; the relative error takes 3 poles, 1 zero."""
    num, den = [0.3556, 5.468], np.polymul([1.0, 607.0], [1.0, 0.56, 4.35])
    w = np.geomspace(5.0, 785.0, 20)
    rng = np.random.default_rng(1)
    shift = np.exp(-0.5j * w / RATE)
    g_id, g_val = (_tf(num, den, w) * shift * (1 + 0.015 * rng.standard_normal(len(w)))
                   for _ in range(2))
    search = order_search(w, g_id, g_val, 1.0 / RATE)
    c = choose_order(search, w, g_val, 1.0 / RATE)
    assert (c.n_poles, c.n_zeros) == (3, 1)
    assert np.min(np.abs(np.roots(c.den) + 607.0)) < 0.05 * 607.0


def _run(scale: float, harmonics: np.ndarray, phases: np.ndarray
         ) -> tuple[np.ndarray, np.ndarray]:
    """The shipped Z axis with 0.05 V static and 0.03 V Coulomb friction under a P hold,
    a multisine of 0.2 V per line (x scale) added: (applied command V, position m)."""
    ax = replace(load_machine_model().axes["z"], friction=Friction(0.05, 0.03))
    k = np.arange(3 * P)
    ms = scale * sum(0.2 * np.sin(2 * np.pi * h * k / P + p) for h, p in zip(harmonics, phases))
    plant = AxisPlant(ax, RATE)
    u, y = np.empty(len(k)), np.empty(len(k))
    for i, v in enumerate(ms):
        y[i] = plant.output()
        u[i] = float(v) - KP * y[i]
        plant.apply(u[i])
    return u, y


def test_the_frequency_domain_fit_replaces_a_refinement_friction_misleads():
    """Under stick-slip the output-error refinement moves Z's -607 rad/s pole far (its cost
    is the slow lines friction distorts); the fit of the linear lines keeps it within 3 %
    and the model within 3 % at 75 rad/s (the
    refined one is more than 10 % off)."""
    h = np.unique(np.round(np.geomspace(1, 500, 25)).astype(int))
    phases = np.random.default_rng(0).uniform(0, 2 * np.pi, len(h))
    (ui, yi), (uv, yv) = _run(1.0, h, phases), _run(0.7, h, phases)
    ai, av = periodic_average(ui, yi, P, 2, 1), periodic_average(uv, yv, P, 2, 1)
    fi = frf_at_lines(ai.u_avg, ai.y_avg, h, ai.u_periods, ai.y_periods)
    fv = frf_at_lines(av.u_avg, av.y_avg, h, av.u_periods, av.y_periods)
    lin = linear_lines(fi.g, fv.g, fi.g_var, fv.g_var)
    assert 0 < int((~lin).sum()) < 4  # the lowest lines, near the 2 rad/s pair
    res = identify(ui, yi, RATE, P, 2, 1, h, 3, 1, verify=Record(uv, yv, P, 2, 1, tuple(h)))
    assert np.min(np.abs(res.poles + 607.0)) > 0.3 * 607.0  # the refinement misled
    out, refit = refit_if_nonlinear(res, lin, fv.g, ui, yi, uv, yv, P, 2, 2, 1)
    assert refit
    assert np.min(np.abs(out.poles + 606.94)) < 0.03 * 606.94
    true = load_machine_model().axes["z"]
    w75 = np.array([75.0])
    assert abs(_tf(out.num, out.den, w75)[0] / _tf(true.num, true.den, w75)[0] - 1.0) < 0.03
    assert abs(_tf(res.num, res.den, w75)[0] / _tf(true.num, true.den, w75)[0] - 1.0) > 0.1
    assert len(out.pole_uncertainty) == 3 and np.all(np.isfinite(out.pole_uncertainty))
    assert np.isfinite(out.fit_val_percent) and np.isfinite(out.fit_val_freq_percent)
    assert relative_error(out.g_meas, out.g_model, lin) < 0.05
    # a refined model that fits as well is kept
    same, kept = refit_if_nonlinear(out, lin, fv.g, ui, yi, uv, yv, P, 2, 2, 1)
    assert not kept and same is out


def test_too_few_linear_lines_for_the_order_keep_the_refined_model():
    """Six linear lines cannot carry 6 poles and 5 zeros: the output-error model stays."""
    h = np.unique(np.round(np.geomspace(1, 500, 25)).astype(int))
    phases = np.random.default_rng(0).uniform(0, 2 * np.pi, len(h))
    u, y = _run(1.0, h, phases)
    res = identify(u, y, RATE, P, 2, 1, h, 3, 1)
    mask = np.zeros(len(h), bool)
    mask[-MIN_LINEAR_LINES:] = True
    out, refit = refit_if_nonlinear(replace(res, poles=np.zeros(6), zeros=np.zeros(5)), mask,
                                    res.g_meas, u, y, u, y, P, 2, 2, 1)
    assert not refit and out.poles.shape == (6,)
