"""Tests for the seven-phase S-curve (mill_trajectory.scurve)."""

import math

import numpy as np
import pytest
import ruckig

from mill_trajectory.scurve import ScurveLimits, ScurveProfile, plan_scurve, reachable_speed

REL = 1e-9


def _random_case(rng: np.random.Generator) -> tuple[float, ScurveLimits]:
    lim = ScurveLimits(
        velocity=10 ** rng.uniform(-3.5, -0.5),
        acceleration=10 ** rng.uniform(-2, 1),
        jerk=10 ** rng.uniform(0, 4),
    )
    return 10 ** rng.uniform(-8, -0.5), lim


def _kind(p: ScurveProfile) -> str:
    if p.t_v > 0:
        return "cruise"
    return "accel_reached" if p.t_a > 0 else "triangular"


def _dense(p: ScurveProfile, n: int = 4001) -> np.ndarray:
    b = np.cumsum([0, p.t_j, p.t_a, p.t_j, p.t_v, p.t_j, p.t_a, p.t_j])
    return np.sort(np.concatenate([np.linspace(0.0, p.duration, n), b, b * (1 + 1e-12)]))


def test_limits_hold_random_cases() -> None:
    rng = np.random.default_rng(1234)
    kinds: dict[str, int] = {}
    for _ in range(200):
        length, lim = _random_case(rng)
        p = plan_scurve(length, lim)
        kinds[_kind(p)] = kinds.get(_kind(p), 0) + 1
        t = _dense(p)
        s, v, a, j = p.evaluate(t)
        assert np.all(np.abs(v) <= lim.velocity * (1 + REL))
        assert np.all(np.abs(a) <= lim.acceleration * (1 + REL))
        assert np.all(np.abs(j) <= lim.jerk * (1 + REL))
        assert np.all(np.diff(s) >= 0.0)
        assert np.all(v >= 0.0)
        assert s.min() >= 0.0 and s.max() <= length
        assert s[-1] == length and v[-1] == 0.0 and a[-1] == 0.0
        assert s[0] == 0.0 and v[0] == 0.0 and a[0] == 0.0
        assert p.duration == pytest.approx(4 * p.t_j + 2 * p.t_a + p.t_v, rel=1e-15)
    # every case type is exercised
    assert all(kinds.get(k, 0) >= 20 for k in ("cruise", "accel_reached", "triangular")), kinds


def test_derivatives_consistent() -> None:
    """v, a, j are the time derivatives of s, v, a (central differences)."""
    rng = np.random.default_rng(7)
    for _ in range(30):
        length, lim = _random_case(rng)
        p = plan_scurve(length, lim)
        t = np.linspace(0.0, p.duration, 20001)
        h = 1e-6 * p.duration
        s_p, v_p, a_p, _ = p.evaluate(t + h)
        s_m, v_m, a_m, _ = p.evaluate(t - h)
        _, v, a, j = p.evaluate(t)
        inner = (t > h) & (t < p.duration - h)
        eps = np.finfo(float).eps
        # truncation error (jerk / kinks) plus rounding error of the differences
        tol_v = lim.jerk * h**2 + 8 * eps * length / h
        tol_a = lim.jerk * h + 8 * eps * lim.velocity / h
        assert np.allclose(((s_p - s_m) / (2 * h))[inner], v[inner], rtol=0, atol=tol_v)
        assert np.allclose(((v_p - v_m) / (2 * h))[inner], a[inner], rtol=0, atol=tol_a)
        # jerk is discontinuous at phase boundaries; compare where it is continuous
        a_fd = (a_p - a_m) / (2 * h)
        ok = inner & np.isclose(a_fd, j, atol=1e-6 * lim.jerk)
        assert ok.sum() >= 0.99 * inner.sum()


def test_continuity_at_phase_boundaries() -> None:
    p = plan_scurve(0.004, ScurveLimits(0.01, 0.2, 5.0))
    assert p.t_j > 0 and p.t_a > 0 and p.t_v > 0
    b = np.cumsum([p.t_j, p.t_a, p.t_j, p.t_v, p.t_j, p.t_a])
    eps = 1e-9 * p.duration
    lo = p.evaluate(b - eps)
    hi = p.evaluate(b + eps)
    assert np.allclose(lo[0], hi[0], atol=1e-12)
    assert np.allclose(lo[1], hi[1], atol=1e-10)
    assert np.allclose(lo[2], hi[2], atol=1e-7)


def test_duration_continuous_across_case_boundaries() -> None:
    v, a, j = 0.01, 0.1, 10.0
    lim = ScurveLimits(v, a, j)
    l_acc = 2 * a**3 / j**2  # just reaches a_max (t_a = 0)
    l_vel = v * (a / j + v / a)  # just reaches v_max (t_v = 0)
    for boundary in (l_acc, l_vel):
        below = plan_scurve(boundary * (1 - 1e-9), lim)
        above = plan_scurve(boundary * (1 + 1e-9), lim)
        assert above.duration == pytest.approx(below.duration, rel=1e-8)
    # a case where the acceleration limit can never be reached (v < a^2/j)
    lim2 = ScurveLimits(0.0005, 0.1, 10.0)
    l_vel2 = 2 * lim2.velocity * math.sqrt(lim2.velocity / lim2.jerk)
    below = plan_scurve(l_vel2 * (1 - 1e-9), lim2)
    above = plan_scurve(l_vel2 * (1 + 1e-9), lim2)
    assert below.t_a == 0 and above.t_a == 0 and above.t_v > 0
    assert above.duration == pytest.approx(below.duration, rel=1e-8)


def test_known_profile() -> None:
    # v=0.01, a=0.1, j=10: t_j=0.01, t_a=0.09, ramp distance 0.0011 m, cruise 0.39 s
    p = plan_scurve(0.005, ScurveLimits(0.01, 0.1, 10.0))
    assert p.t_j == pytest.approx(0.01)
    assert p.t_a == pytest.approx(0.09)
    assert p.t_v == pytest.approx(0.39)
    assert p.duration == pytest.approx(0.61)
    # triangular: L = 2 j t_j^3
    q = plan_scurve(2 * 10.0 * 0.002**3, ScurveLimits(0.01, 0.1, 10.0))
    assert q.t_j == pytest.approx(0.002) and q.t_a == 0 and q.t_v == 0


def test_zero_length_and_clamping() -> None:
    lim = ScurveLimits(0.01, 0.1, 10.0)
    z = plan_scurve(0.0, lim)
    assert z.duration == 0.0
    s, v, a, j = z.evaluate(np.array([-1.0, 0.0, 1.0]))
    assert np.all(s == 0) and np.all(v == 0) and np.all(a == 0) and np.all(j == 0)
    p = plan_scurve(0.003, lim)
    s, v, a, j = p.evaluate(np.array([-1.0, p.duration, p.duration + 5.0]))
    assert s.tolist() == [0.0, 0.003, 0.003]
    assert v.tolist() == [0.0, 0.0, 0.0] and a.tolist() == [0.0, 0.0, 0.0]
    s0, *_ = p.evaluate(0.5 * p.duration)  # scalar input keeps its shape
    assert np.ndim(s0) == 0 and float(s0) == pytest.approx(0.0015)


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf])
def test_invalid_limits(bad: float) -> None:
    with pytest.raises(ValueError, match="velocity"):
        ScurveLimits(bad, 1.0, 1.0)
    with pytest.raises(ValueError, match="acceleration"):
        ScurveLimits(1.0, bad, 1.0)
    with pytest.raises(ValueError, match="jerk"):
        ScurveLimits(1.0, 1.0, bad)


@pytest.mark.parametrize("bad", [-1e-3, math.nan, math.inf])
def test_invalid_length(bad: float) -> None:
    with pytest.raises(ValueError, match="length"):
        plan_scurve(bad, ScurveLimits(1.0, 1.0, 1.0))


def test_matches_ruckig() -> None:
    """Our closed form is time-optimal: same duration and same s(t) as Ruckig."""
    rng = np.random.default_rng(99)
    otg = ruckig.Ruckig(1)
    for _ in range(50):
        lim = ScurveLimits(
            10 ** rng.uniform(-3, -1), 10 ** rng.uniform(-1.5, 0.5), 10 ** rng.uniform(0.5, 3)
        )
        length = 10 ** rng.uniform(-5, -1)
        inp = ruckig.InputParameter(1)
        inp.current_position = [0.0]
        inp.target_position = [length]
        inp.max_velocity = [lim.velocity]
        inp.max_acceleration = [lim.acceleration]
        inp.max_jerk = [lim.jerk]
        traj = ruckig.Trajectory(1)
        assert otg.calculate(inp, traj) == ruckig.Result.Working
        p = plan_scurve(length, lim)
        assert p.duration == pytest.approx(traj.duration, rel=1e-3)
        for t in np.linspace(0.0, p.duration, 7):
            pos, vel, _acc = traj.at_time(min(t, traj.duration))
            s, v, _a, _j = p.evaluate(np.array([t]))
            assert s[0] == pytest.approx(pos[0], abs=2e-3 * length)
            assert v[0] == pytest.approx(vel[0], abs=2e-3 * lim.velocity)


def test_reachable_speed_from_a_speed_near_zero():
    """From 1.7e-305 m/s the cubic's linear term underflows (p r is 0): the speed reached is
    then the one from rest, plus that start."""
    from_rest = reachable_speed(0.0, 1e-3, 5e-3, 5e-2)
    assert reachable_speed(1.67e-305, 1e-3, 5e-3, 5e-2) == from_rest
    assert reachable_speed(1e-9, 1e-3, 5e-3, 5e-2) == pytest.approx(from_rest, rel=1e-5)
