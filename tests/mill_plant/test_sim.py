"""Tests for the simulated machine (mill_plant.sim)."""

import math

import numpy as np
import pytest
import scipy.signal as sig

from mill_common.machine import load_machine_model
from mill_plant.disturbance import DisturbanceTable, Noise, Sinusoid
from mill_plant.sim import AxisPlant, MachineSim, clamp, quantize

MODEL = load_machine_model()
RES = 10e-9


# -- quantize -------------------------------------------------------------------------

def test_quantize_round_half_up():
    assert quantize(0.25, 0.5) == 0.5
    assert quantize(0.24, 0.5) == 0.0
    assert quantize(-0.25, 0.5) == 0.0  # half rounds up (towards +inf), not away from 0
    assert quantize(-0.26, 0.5) == -0.5
    assert quantize(-0.75, 0.5) == -0.5
    assert quantize(0.75, 0.5) == 1.0
    assert quantize(1.0, 0.5) == 1.0


def test_quantize_encoder_counts():
    assert quantize(123.4e-9, RES) == pytest.approx(120e-9, rel=1e-12)
    assert quantize(126e-9, RES) == pytest.approx(130e-9, rel=1e-12)
    assert quantize(-123.4e-9, RES) == pytest.approx(-120e-9, rel=1e-12)
    assert quantize(-126e-9, RES) == pytest.approx(-130e-9, rel=1e-12)
    assert quantize(3e-9, RES) == 0.0
    y = 0.0123456789
    q = quantize(y, RES)
    assert abs(q - y) <= RES / 2
    assert q / RES == pytest.approx(round(q / RES), abs=1e-6)


def test_quantize_disabled():
    assert quantize(1.234567e-9, 0.0) == 1.234567e-9
    assert quantize(-7.7e-3, 0.0) == -7.7e-3
    assert quantize(5.0, -1.0) == 5.0


def test_clamp():
    assert clamp(12.0, 10.0) == 10.0
    assert clamp(-12.0, 10.0) == -10.0
    assert clamp(3.5, 10.0) == 3.5
    assert clamp(10.0, 10.0) == 10.0


# -- AxisPlant ------------------------------------------------------------------------

def run_axis(axis: str, rate: float, u: np.ndarray) -> np.ndarray:
    p = AxisPlant(MODEL.axes[axis], rate)
    ys = []
    for x in u:
        ys.append(p.output())
        p.apply(float(x))
    return np.array(ys)


def analytic_step(num, den, amplitude, t):
    """Continuous step response y(t) = U (G(0) + sum r_i exp(p_i t) / p_i), from residues."""
    r, p, k = sig.residue(num, den)
    assert len(k) == 0 or np.all(k == 0)
    g0 = num[-1] / den[-1]
    y = g0 + sum(ri * np.exp(pi * t) / pi for ri, pi in zip(r, p))
    return amplitude * np.real(y)


@pytest.mark.parametrize("axis", ["x", "y", "z"])
@pytest.mark.parametrize("rate", [1000.0, 10000.0])
def test_axis_step_matches_zoh_state_space(axis, rate):
    ax = MODEL.axes[axis]
    u = np.full(3000, 2.0)
    y = run_axis(axis, rate, u)
    ref = sig.cont2discrete(sig.tf2ss(ax.num, ax.den), 1.0 / rate, "zoh")
    _, yref, _ = sig.dlsim(ref, u)
    yref = yref[:, 0]
    assert y[0] == 0.0
    assert np.max(np.abs(y - yref)) <= 1e-9 * np.max(np.abs(yref))


@pytest.mark.parametrize("axis", ["x", "y", "z"])
def test_axis_step_equals_sampled_continuous_step(axis):
    """ZOH is exact for a step: y_k = y_c(k T)."""
    ax = MODEL.axes[axis]
    rate, n = 1000.0, 4000
    y = run_axis(axis, rate, np.full(n, 2.0))
    yc = analytic_step(ax.num, ax.den, 2.0, np.arange(n) / rate)
    assert np.max(np.abs(y - yc)) <= 1e-9 * np.max(np.abs(yc))


@pytest.mark.filterwarnings("ignore::scipy.signal.BadCoefficients")
def test_axis_x_step_matches_zoh_of_tf():
    """scipy's tf-form ZOH, as the brief asks; only X keeps 1e-9 in polynomial form.

    (Y and Z's discrete polynomials are ill-conditioned, poles near z = 1: scipy's tf route
    itself is off by up to 1e-4 there, while the state-space and analytic references above
    agree with the plant to 1e-13.)
    """
    ax = MODEL.axes["x"]
    u = np.full(3000, 2.0)
    y = run_axis("x", 1000.0, u)
    num, den, dt = sig.cont2discrete((ax.num, ax.den), 1e-3, "zoh")
    _, yref = sig.dlsim((np.squeeze(num), den, dt), u)
    assert np.max(np.abs(y - yref[:, 0])) <= 1e-9 * np.max(np.abs(yref))


def test_axis_random_input_matches_dlsim():
    ax = MODEL.axes["z"]
    u = np.random.default_rng(2).uniform(-5, 5, 2000)
    y = run_axis("z", 1000.0, u)
    _, yref, _ = sig.dlsim(sig.cont2discrete(sig.tf2ss(ax.num, ax.den), 1e-3, "zoh"), u)
    assert np.max(np.abs(y - yref[:, 0])) <= 1e-9 * np.max(np.abs(yref))


def test_axis_x_settles_to_dc_gain():
    # 1 V held for 3000 s (at 10 Hz) into X: y -> 1389/0.002058 um = 0.6749 m (slow pole 0.0095)
    y = run_axis("x", 10.0, np.ones(30000))
    assert y[-1] == pytest.approx(1389 / 0.002058 * 1e-6, rel=1e-6)


def test_command_clamped():
    p = AxisPlant(MODEL.axes["x"], 1000.0)
    q = AxisPlant(MODEL.axes["x"], 1000.0)
    assert p.limit == 10.0
    assert p.apply(25.0) == 10.0
    q.apply(10.0)
    assert p.apply(-1e9) == -10.0
    q.apply(-10.0)
    assert p.apply(3.0) == 3.0
    q.apply(3.0)
    assert p.output() == q.output() != 0.0
    p.reset()
    assert p.output() == 0.0


def test_clamped_step_response_equals_limit_step():
    y_big = run_axis("y", 1000.0, np.full(500, 50.0))
    y_lim = run_axis("y", 1000.0, np.full(500, 10.0))
    assert np.array_equal(y_big, y_lim)
    assert np.max(np.abs(y_lim)) > 0


# -- MachineSim -----------------------------------------------------------------------

def no_disturbance(n: int = 1000) -> DisturbanceTable:
    return DisturbanceTable([], 1000.0, n, seed=0)


def commands(n: int) -> list[tuple[float, float, float]]:
    rng = np.random.default_rng(8)
    return [tuple(float(v) for v in row) for row in rng.uniform(-12, 12, (n, 3))]


def test_machine_delay_one_tick():
    n = 200
    cmds = commands(n)
    direct = MachineSim(MODEL, 1000.0, no_disturbance(), delay_ticks=0)
    delayed = MachineSim(MODEL, 1000.0, no_disturbance(), delay_ticks=1)
    shifted = MachineSim(MODEL, 1000.0, no_disturbance(), delay_ticks=0)
    first = delayed.apply(cmds[0])
    assert first == (0.0, 0.0, 0.0)  # u_-1 = 0
    shifted.apply((0.0, 0.0, 0.0))
    direct.apply(cmds[0])
    for k in range(1, n):
        applied = delayed.apply(cmds[k])
        assert applied == tuple(clamp(u, 10.0) for u in cmds[k - 1])
        shifted.apply(cmds[k - 1])
        direct.apply(cmds[k])
        assert delayed.measure(k + 1).true == shifted.measure(k + 1).true
    assert delayed.measure(n).true != direct.measure(n).true


def test_machine_without_delay_applies_now():
    sim = MachineSim(MODEL, 1000.0, no_disturbance())
    assert sim.apply((1.0, -20.0, 30.0)) == (1.0, -10.0, 10.0)
    p = AxisPlant(MODEL.axes["y"], 1000.0)
    p.apply(-10.0)
    assert sim.measure(1).true[1] == p.output()


def test_machine_delay_validated():
    with pytest.raises(ValueError, match="delay_ticks"):
        MachineSim(MODEL, 1000.0, no_disturbance(), delay_ticks=2)


def test_measurement_is_quantized_true_plus_disturbance():
    n = 300
    dist = DisturbanceTable([Sinusoid(100e-6, 75.0, 0.0, ("x", "y", "z")),
                             Noise(0.2e-6, 50.0, ("x",))], 1000.0, n, seed=3)
    sim = MachineSim(MODEL, 1000.0, dist)
    ref = [AxisPlant(MODEL.axes[a], 1000.0) for a in "xyz"]
    cmds = commands(n)
    for k in range(n):
        m = sim.measure(k)
        assert m.disturbance == dist.at(k)
        assert m.true == tuple(p.output() for p in ref)
        for i in range(3):
            assert m.measured[i] == quantize(m.true[i] + m.disturbance[i], RES)
            assert abs(m.measured[i] - (m.true[i] + m.disturbance[i])) <= RES / 2 * (1 + 1e-9)
        sim.apply(cmds[k])
        for p, u in zip(ref, cmds[k]):
            p.apply(u)
    # the disturbance reaches the measurement, not the plant state
    assert sim.measure(0).true != (0.0, 0.0, 0.0)
    k = 21
    assert dist.at(k)[2] == pytest.approx(100e-6 * math.sin(75 * k / 1000.0), rel=1e-12)


def test_measurement_beyond_table_has_no_disturbance():
    sim = MachineSim(MODEL, 1000.0, no_disturbance(5))
    m = sim.measure(10)
    assert m.disturbance == (0.0, 0.0, 0.0)
    assert m.measured == (0.0, 0.0, 0.0) == m.true
