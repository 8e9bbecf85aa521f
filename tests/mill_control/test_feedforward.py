"""Model-inverse feedforward on known plants (the shipped axis models)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mill_common.machine import load_machine_model
from mill_control.feedforward import ModelInverseFeedforward
from mill_plant.sim import AxisPlant
from mill_sim.offline import simulate
from mill_sim.scenario import load_scenario
from mill_trajectory.sampler import TrajectoryTable

MACHINE = load_machine_model()


@pytest.mark.parametrize("axis", "xyz")
def test_feedforward_alone_makes_the_exact_plant_follow_the_circle(axis):
    """Open loop, no encoder: the ZOH plant driven by the feedforward alone follows the
    thesis setpoint (5 mm circle, 1.6 mm/s) to below 1 nm RMS."""
    scn = load_scenario("thesis_hinf")
    table = TrajectoryTable(scn.trajectory)
    m = MACHINE.axes[axis]
    ff = ModelInverseFeedforward(m.num, m.den, scn.rate_hz)
    plant = AxisPlant(m, scn.rate_hz)
    i = "xyz".index(axis)
    err = []
    for k in range(scn.n_ticks):
        pos, vel, acc, _ = table.setpoint(k)
        err.append(pos[i] - plant.output())
        plant.apply(ff.step(pos[i], vel[i], acc[i]))
    assert float(np.sqrt(np.mean(np.square(err)))) < 1e-9


def test_closed_loop_with_feedforward_is_at_the_quantisation_floor():
    """thesis_hinf_ff: each axis error is the 10 nm encoder's rounding (10/sqrt(12) nm RMS)
    within 10 %, and the contour error below 0.01 um."""
    scn = load_scenario("thesis_hinf_ff")
    run = simulate(scn).to_run_data()
    floor = 10e-9 / math.sqrt(12.0)
    for i in range(3):
        rms = float(np.sqrt(np.mean(run.tracking[:, i] ** 2)))
        assert 0.9 * floor < rms < 1.1 * floor
    assert float(np.sqrt(np.mean(run.contour_magnitude ** 2))) < 0.01e-6


@pytest.mark.parametrize("axis", "xyz")
def test_constant_setpoint_gives_the_setpoint_over_the_dc_gain(axis):
    """A setpoint at rest: the command settles at r / G(0), G(0) = num(0) / den(0)."""
    m = MACHINE.axes[axis]
    rate = 1.0 if axis != "z" else 1000.0  # X, Y zeros at -0.024 rad/s: 50 tau at 1 Hz
    ff = ModelInverseFeedforward(m.num, m.den, rate)
    r = 1.7e-3
    for _ in range(2000):
        u = ff.step(r, 0.0, 0.0)
    dc = m.num[-1] / m.den[-1]  # m/V
    assert u == pytest.approx(r / dc, rel=1e-9)
    assert ff.dc_volts(r) == pytest.approx(r / dc, rel=1e-12)


def test_refuses_a_model_it_cannot_invert():
    with pytest.raises(ValueError, match="right half plane"):
        ModelInverseFeedforward([1.0, -2.0], [1.0, 3.0, 2.0], 1000.0)
    with pytest.raises(ValueError, match="jerk"):
        ModelInverseFeedforward([1.0], [1.0, 3.0, 3.0, 1.0], 1000.0)


def test_the_feedforward_model_drops_a_structural_mode_above_relative_degree_two():
    from mill_control.feedforward import feedforward_model

    num = np.array([5.48e5, 1.367e4]) * 1e-6 * 300.0 ** 2
    den = np.polymul([1, 1.644, 8.198, 0.06571], [1, 2 * 0.03 * 300, 300.0 ** 2])
    n, d = feedforward_model(num, den)
    assert len(d) == 4 and np.allclose(np.roots(d), np.roots([1, 1.644, 8.198, 0.06571]))
    assert np.polyval(n, 0) / np.polyval(d, 0) == pytest.approx(np.polyval(num, 0)
                                                                / np.polyval(den, 0))
    ModelInverseFeedforward(n, d, 1000.0)  # relative degree 2: it inverts
    shipped = load_machine_model().axes["z"]
    same = feedforward_model(shipped.num, shipped.den)
    assert np.allclose(same[1], np.trim_zeros(np.asarray(shipped.den, float), "f"))
