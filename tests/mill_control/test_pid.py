"""Tests for the discrete PID (mill_control.pid), against hand-computed sequences."""

import math

import numpy as np
import pytest

from mill_control.pid import GAIN_UNITS, PidController, PidGains, pid_system

# kp 2 V/m, ki 10 V/(m s), kd 0.5 V s/m, N 100 rad/s at 100 Hz: N T = 1, so 1/(1+NT) = 1/2,
# ki T = 0.1, kd N = 50.
G = PidGains(kp=2.0, ki=10.0, kd=0.5, n=100.0)
RATE = 100.0
E = [1.0, 1.0, 0.5, -1.0]
# i_k = i_{k-1} + 0.1 e_k:                       0.1, 0.2, 0.25, 0.15
# d_k = (d_{k-1} + 50 (e_k - e_{k-1})) / 2:      25, 12.5, -6.25, -40.625
# u_k = 2 e_k + i_k + d_k:                       27.1, 14.7, -5.0, -42.475
U = [27.1, 14.7, -5.0, -42.475]


def run(pid, errors, ff=None):
    ff = ff or [0.0] * len(errors)
    return [pid.step(e, f) for e, f in zip(errors, ff)]


def test_hand_sequence_unclamped():
    out = run(PidController(G, RATE), E)
    assert [u for u, _ in out] == pytest.approx(U, rel=1e-13)
    assert [s for _, s in out] == [False] * 4


def test_hand_sequence_with_feedforward():
    ff = [0.3, -0.3, 0.0, 1.0]
    out = run(PidController(G, RATE), E, ff)
    assert [u for u, _ in out] == pytest.approx([27.4, 14.4, -5.0, -41.475], rel=1e-13)


def test_hand_sequence_thesis_x_gains_v_per_mm():
    # X: kp 1, ki 0.01, kd 0.0005 (V/mm), N 100, at 1 kHz: N T = 0.1
    g = PidGains.from_unit(1.0, 0.01, 0.0005, 100.0, "V/mm")
    out = run(PidController(g, 1000.0), [1e-6, 2e-6, 2e-6])
    # k0: i = 10*1e-3*1e-6 = 1e-8, d = 50*1e-6/1.1 = 4.5454545e-5, u = 1e-3 + i + d
    # k1: i = 3e-8, d = (4.5454545e-5 + 50e-6)/1.1 = 8.6776860e-5, u = 2e-3 + i + d
    # k2: i = 5e-8, d = 8.6776860e-5/1.1 = 7.8888054e-5, u = 2e-3 + i + d
    expect = [0.0010454645454545453, 0.002086806859504132, 0.002078938054094666]
    assert [u for u, _ in out] == pytest.approx(expect, rel=1e-12)


def test_reset():
    pid = PidController(G, RATE)
    first = run(pid, E)
    pid.reset()
    assert run(pid, E) == first


def test_clamp_and_saturated_flag_anti_windup_on():
    out = run(PidController(G, RATE, limit_v=10.0), E)
    # k0: raw 27.1 > 10, error > 0: integral frozen at 0 -> raw 27 -> u 10
    # k1: i would be 0.1, raw 14.6 > 10: frozen at 0 -> u 10
    # k2: i = 0.05, d = -6.25, raw = 1 + 0.05 - 6.25 = -5.2 (inside)
    # k3: i would be -0.05, raw -42.675 < -10 with e < 0: frozen at 0.05 -> u -10
    assert [u for u, _ in out] == pytest.approx([10.0, 10.0, -5.2, -10.0], rel=1e-13)
    assert [s for _, s in out] == [True, True, False, True]


def test_clamp_anti_windup_off_integrates_through():
    out = run(PidController(G, RATE, limit_v=10.0, anti_windup=False), E)
    # integral as unclamped: 0.1, 0.2, 0.25 -> k2 u = 1 + 0.25 - 6.25 = -5.0
    assert [u for u, _ in out] == pytest.approx([10.0, 10.0, -5.0, -10.0], rel=1e-13)
    assert [s for _, s in out] == [True, True, False, True]


INTEGRATOR = PidGains(kp=0.0, ki=100.0, kd=0.0, n=0.0)  # ki T = 1 at 100 Hz


def test_windup_recovery_on_vs_off():
    errors = [1.0] * 10 + [-1.0] * 8
    on = run(PidController(INTEGRATOR, RATE, limit_v=5.0), errors)
    off = run(PidController(INTEGRATOR, RATE, limit_v=5.0, anti_windup=False), errors)
    # both climb 1..5 and stay clamped at 5
    assert [u for u, _ in on[:10]] == pytest.approx([1, 2, 3, 4, 5, 5, 5, 5, 5, 5], abs=1e-12)
    assert [u for u, _ in off[:10]] == pytest.approx([1, 2, 3, 4, 5, 5, 5, 5, 5, 5], abs=1e-12)
    assert [s for _, s in on[:10]] == [False] * 5 + [True] * 5
    # anti-windup: the integral stopped at 5, so it leaves the limit at once
    assert [u for u, _ in on[10:]] == pytest.approx([4, 3, 2, 1, 0, -1, -2, -3], abs=1e-12)
    # no anti-windup: the integral reached 10 and must unwind for 5 ticks first
    assert [u for u, _ in off[10:]] == pytest.approx([5, 5, 5, 5, 5, 4, 3, 2], abs=1e-12)
    assert [s for _, s in off[10:]] == [True] * 4 + [False] * 4


def test_anti_windup_integrates_out_of_the_limit():
    # saturated high by feedforward while the error is negative: integrating helps, allowed
    pid = PidController(INTEGRATOR, RATE, limit_v=5.0)
    u, sat = pid.step(-1.0, feedforward=20.0)
    assert (u, sat) == (5.0, True)
    u, sat = pid.step(0.0)
    assert u == pytest.approx(-1.0, abs=1e-12) and not sat
    # saturated low while the error is negative: frozen
    pid = PidController(INTEGRATOR, RATE, limit_v=5.0)
    assert pid.step(-1.0, feedforward=-20.0) == (-5.0, True)
    assert pid.step(0.0) == (0.0, False)


def test_from_unit():
    g = PidGains.from_unit(1.0, 0.01, 0.0005, 100.0, "V/mm")
    assert (g.kp, g.ki, g.kd, g.n) == pytest.approx((1e3, 10.0, 0.5, 100.0), rel=1e-15)
    g = PidGains.from_unit(1.5, 0.01, 0.0005, 100.0, "V/um")
    assert (g.kp, g.ki, g.kd, g.n) == pytest.approx((1.5e6, 1e4, 500.0, 100.0), rel=1e-15)
    assert PidGains.from_unit(2.0, 3.0, 4.0, 5.0, "V/m") == PidGains(2.0, 3.0, 4.0, 5.0)
    assert GAIN_UNITS == {"V/m": 1.0, "V/mm": 1e3, "V/um": 1e6}
    with pytest.raises(ValueError, match=r"unknown gain unit 'V/in' \(one of: V/m, V/mm, V/um\)"):
        PidGains.from_unit(1.0, 0.0, 0.0, 100.0, "V/in")


def test_bad_rate_refused():
    for rate in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="rate must be > 0"):
            PidController(G, rate)


@pytest.mark.parametrize("gains,rate", [
    (G, RATE),
    (PidGains.from_unit(1.0, 0.01, 0.0005, 100.0, "V/mm"), 1000.0),
    (PidGains.from_unit(0.4, 0.005, 0.0005, 100.0, "V/mm"), 10000.0),
    (PidGains(3.0, 0.0, 0.2, 50.0), 1000.0),  # no integral
    (PidGains(3.0, 7.0, 0.0, 50.0), 1000.0),  # no derivative
])
def test_pid_system_equals_controller(gains, rate):
    sysd = pid_system(gains, 1.0 / rate)
    assert sysd.dt == pytest.approx(1.0 / rate, rel=1e-15)
    e = np.random.default_rng(17).standard_normal(2000) * 1e-5
    pid = PidController(gains, rate)
    st = sysd.stepper()
    u_pid = np.array([pid.step(float(x))[0] for x in e])
    u_sys = np.array([st.step(float(x)) for x in e])
    assert np.max(np.abs(u_sys - u_pid)) <= 1e-12 * np.max(np.abs(u_pid))


def test_pid_system_structure():
    dt = 0.01
    s = pid_system(G, dt)
    assert sorted(s.poles().real) == pytest.approx([0.5, 1.0], rel=1e-15)
    assert s.d == pytest.approx(2.0 + 0.1 + 25.0, rel=1e-14)  # kp + ki T + kd N a
    assert s.dcgain() == math.inf  # integrator
    pd = pid_system(PidGains(3.0, 0.0, 0.2, 50.0), dt)
    assert pd.order == 1
    assert pd.dcgain() == pytest.approx(3.0, rel=1e-12)  # derivative has no DC gain
    p_only = pid_system(PidGains(3.0, 0.0, 0.0, 50.0), dt)
    assert p_only.order == 0 and p_only.d == 3.0
    # frequency response of ki T z/(z-1) + kd N a (z-1)/(z-a) + kp at one point
    w = 7.0
    z = np.exp(1j * w * dt)
    a = 1 / (1 + 100.0 * dt)
    h = 2.0 + 0.1 * z / (z - 1) + 50.0 * a * (z - 1) / (z - a)
    assert s.freqresp(np.array([w]))[0] == pytest.approx(h, rel=1e-12)
