"""Dry friction estimated from two amplitudes (mill_plant.ident_friction)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from mill_common.machine import Friction, load_machine_model
from mill_plant.ident_friction import (
    KEEP_FRACTION,
    backward_velocity,
    effective_input,
    estimate_friction,
)
from mill_plant.sim import AxisPlant

RATE = 1000.0


def _driven(friction: Friction, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The plant's inputs and positions of the shipped Y axis with `friction` under `u`."""
    plant = AxisPlant(replace(load_machine_model().axes["y"], friction=friction), RATE)
    inputs, pos = np.empty(len(u)), np.empty(len(u))
    for k, v in enumerate(u):
        pos[k] = plant.output()
        inputs[k] = plant.apply(float(v))
    return inputs, pos


def test_the_effective_input_is_the_simulators():
    """From the commands and the positions alone, the input that reached the plant, tick
    for tick (sliding, standing and breaking away all occur)."""
    f = Friction(0.05, 0.03)
    t = np.arange(4000) / RATE
    u = 0.06 * np.sin(3.0 * t) + 0.04 * np.sin(40.0 * t) + 0.01 * np.sin(170.0 * t)
    inputs, pos = _driven(f, u)
    got = effective_input(u, backward_velocity(pos, RATE), f.static_v, f.coulomb_v,
                          f.stuck_velocity_m_s)
    assert np.max(np.abs(got - inputs)) < 1e-12
    stood = np.abs(backward_velocity(pos, RATE)) < f.stuck_velocity_m_s
    assert 0 < np.sum(stood & (inputs == 0.0)) < len(u) // 2  # it stood some of the time


def test_the_levels_that_make_the_two_amplitudes_agree():
    """A disagreement that vanishes at 30 mV sliding and twice that standing is found to
    four digits and kept; one friction does not explain is not kept."""
    def mismatch(static_v: float, coulomb_v: float) -> float:
        return 0.2 * abs(coulomb_v - 0.03) / 0.03 + 0.05 * abs(static_v - 2 * coulomb_v) + 1e-4

    fit = estimate_friction(mismatch)
    assert fit.coulomb_v == pytest.approx(0.03, rel=1e-4)
    assert fit.static_v == pytest.approx(0.06, rel=1e-4)
    assert fit.kept and fit.mismatch_without == pytest.approx(0.2001)
    flat = estimate_friction(lambda s, c: 0.1 - 0.01 * min(c, 0.1))
    assert flat.mismatch > KEEP_FRACTION * flat.mismatch_without and not flat.kept
    none = estimate_friction(lambda s, c: 0.1 + c)
    assert none.coulomb_v == 0.0 and not none.kept
