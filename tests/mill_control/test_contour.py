"""Tests for the contour error and the cross-coupling controller (mill_control.contour)."""

import math

import numpy as np
import pytest

from mill_control.contour import ContourSample, CrossCoupling, contour_error
from mill_control.pid import PidController, PidGains


def test_tangent_along_x():
    s = contour_error((1.0, 2.0, 3.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0))
    assert isinstance(s, ContourSample)
    assert s.tracking == (1.0, 2.0, 3.0)
    assert s.contour == (0.0, 2.0, 3.0)
    assert s.magnitude == pytest.approx(math.sqrt(13.0), rel=1e-15)


def test_tracking_is_reference_minus_measured():
    s = contour_error((5.0, 5.0, 5.0), (4.0, 7.0, 5.5), (0.0, 0.0, 1.0))
    assert s.tracking == (1.0, -2.0, -0.5)
    assert s.contour == (1.0, -2.0, 0.0)
    assert s.magnitude == pytest.approx(math.sqrt(5.0), rel=1e-15)


def test_tangent_45_deg_in_yz_plane():
    c = math.sqrt(0.5)
    t = (0.0, c, c)
    # error along the tangent: no contour error
    s = contour_error((0.0, 1e-6, 1e-6), (0.0, 0.0, 0.0), t)
    assert s.contour == pytest.approx((0.0, 0.0, 0.0), abs=1e-21)
    assert s.magnitude < 1e-21
    # error along the in-plane normal (0, 1, -1)/sqrt2: all of it is contour error
    s = contour_error((0.0, 1e-6, -1e-6), (0.0, 0.0, 0.0), t)
    assert s.contour == pytest.approx((0.0, 1e-6, -1e-6), rel=1e-15)
    assert s.magnitude == pytest.approx(math.sqrt(2) * 1e-6, rel=1e-15)
    # error along y only: half along the tangent, the contour part is (0, 1/2, -1/2)
    s = contour_error((0.0, 2e-6, 0.0), (0.0, 0.0, 0.0), t)
    assert s.contour == pytest.approx((0.0, 1e-6, -1e-6), rel=1e-12)
    # x is normal to this tangent
    s = contour_error((3e-6, 0.0, 0.0), (0.0, 0.0, 0.0), t)
    assert s.contour == pytest.approx((3e-6, 0.0, 0.0), rel=1e-15)


def test_zero_error():
    s = contour_error((0.1, -0.2, 0.3), (0.1, -0.2, 0.3), (0.6, 0.8, 0.0))
    assert s.tracking == (0.0, 0.0, 0.0)
    assert s.contour == (0.0, 0.0, 0.0)
    assert s.magnitude == 0.0


def test_error_parallel_to_tangent():
    t = np.array([1.0, 2.0, 2.0]) / 3.0
    e = 4e-6 * t
    s = contour_error(tuple(e), (0.0, 0.0, 0.0), tuple(t))
    assert s.magnitude < 1e-20
    assert s.tracking == pytest.approx(tuple(e), rel=1e-15)


def test_contour_orthogonal_to_tangent_random():
    rng = np.random.default_rng(4)
    for _ in range(50):
        t = rng.standard_normal(3)
        t /= np.linalg.norm(t)
        r, y = rng.standard_normal(3) * 1e-3, rng.standard_normal(3) * 1e-3
        s = contour_error(r, y, t)
        c = np.array(s.contour)
        e = r - y
        assert abs(c @ t) < 1e-15
        assert np.allclose(c, e - (e @ t) * t, rtol=0, atol=1e-18)
        # Pythagoras: |e|^2 = |contour|^2 + (e.t)^2
        assert s.magnitude ** 2 + (e @ t) ** 2 == pytest.approx(e @ e, rel=1e-12)


CC = PidGains.from_unit(0.4, 0.005, 0.0005, 100.0, "V/mm")


def test_cross_coupling_is_pid_per_component():
    rate, limit = 1000.0, 10.0
    cc = CrossCoupling(CC, rate, limit)
    pids = [PidController(CC, rate, limit) for _ in range(3)]
    rng = np.random.default_rng(6)
    eps = rng.standard_normal((300, 3)) * 5e-6
    for row in eps:
        out = cc.step(tuple(row))
        expect = tuple(p.step(float(v))[0] for p, v in zip(pids, row))
        assert out == expect
    assert any(v != 0.0 for v in out)


def test_cross_coupling_components_independent_and_clamped():
    cc = CrossCoupling(PidGains(1e6, 0.0, 0.0, 100.0), 1000.0, 10.0)
    # 1e6 V/m: 2 um -> 2 V, 30 um -> 30 V clamped to 10, -1 mm -> -10
    assert cc.step((2e-6, 30e-6, -1e-3)) == pytest.approx((2.0, 10.0, -10.0), rel=1e-15)
    assert cc.step((0.0, 0.0, 0.0)) == (0.0, 0.0, 0.0)


def test_cross_coupling_reset():
    cc = CrossCoupling(CC, 1000.0, 10.0)
    seq = [(1e-6, 0.0, -2e-6), (3e-6, 1e-6, 0.0), (0.0, 0.0, 5e-6)]
    first = [cc.step(e) for e in seq]
    cc.reset()
    assert [cc.step(e) for e in seq] == first
    # first tick from rest: (kp + ki T + kd N/(1+NT)) e, with kp 400, ki T 5e-3, kd N / 1.1
    k0 = 400.0 + 5.0 * 1e-3 + 0.5 * 100.0 / 1.1
    assert first[0] == pytest.approx((k0 * 1e-6, 0.0, -k0 * 2e-6), rel=1e-12)
