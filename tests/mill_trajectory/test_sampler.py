"""Tests for control-rate sampling (mill_trajectory.sampler)."""

import math

import numpy as np
import pytest

from mill_trajectory.paths import InclinedCircle, Line, Polyline, Square
from mill_trajectory.sampler import TrajectoryTable, check_travel, sample_path
from mill_trajectory.scurve import ScurveLimits, plan_scurve

LIM = ScurveLimits(velocity=0.01, acceleration=0.1, jerk=10.0)


def test_tick_count_and_final_rest() -> None:
    line = Line([0, 0, 0], [0.003, 0, 0])
    dur = plan_scurve(0.003, LIM).duration
    for rate, extra in [(1000.0, 0), (997.0, 5), (50_000.0, 0)]:
        tr = sample_path(line, LIM, rate, extra_ticks=extra)
        assert tr.duration == pytest.approx(dur)
        assert tr.n_ticks == math.ceil(dur * rate) + 1 + extra == len(tr.position)
        assert (tr.n_ticks - 1 - extra) / rate >= dur - 1e-12
        tail = slice(tr.n_ticks - 1 - extra, None)
        assert np.all(tr.position[tail] == [0.003, 0, 0])
        assert np.all(tr.velocity[tail] == 0) and np.all(tr.acceleration[tail] == 0)
        assert np.all(tr.path_speed[tail] == 0)
        assert np.all(tr.tangent[tail] == [1, 0, 0])
        assert np.all(tr.position[0] == 0) and np.all(tr.velocity[0] == 0)
        for arr in (tr.position, tr.velocity, tr.acceleration, tr.tangent):
            assert arr.shape == (tr.n_ticks, 3) and arr.dtype == np.float64


def test_square_exact_stop_at_corners() -> None:
    sq = Square(0.005, plane="xy")
    seg_dur = plan_scurve(0.005, LIM).duration  # 0.61 s: corners land on 1 kHz ticks
    tr = sample_path(sq, LIM, 1000.0)
    assert tr.duration == pytest.approx(4 * seg_dur)
    for i, direction in enumerate([[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]]):
        k = round(i * seg_dur * 1000.0)
        assert np.all(tr.velocity[k] == 0) and tr.path_speed[k] == 0
        assert np.allclose(tr.position[k], sq.points[i], atol=1e-15)
        assert np.allclose(tr.tangent[k], direction)  # direction about to be traversed
        if i > 0:
            assert np.allclose(tr.tangent[k - 1], tr.tangent[k - 2])  # still the old one
    assert np.allclose(np.linalg.norm(tr.tangent, axis=1), 1.0)
    assert tr.path_speed.max() <= LIM.velocity * (1 + 1e-9)
    assert np.all(tr.path_speed >= 0)
    acc = np.linalg.norm(tr.acceleration, axis=1)
    assert acc.max() <= LIM.acceleration * (1 + 1e-9)
    # all samples on the square
    assert np.allclose(sq.distance(tr.position), 0.0, atol=1e-15)


def test_corner_speed_between_ticks() -> None:
    """With corners between ticks, the speed near each corner is bounded by j dt^2 / 2."""
    rate = 997.0
    sq = Square(0.002, start=(0.001, 0.001, 0.0), plane="yz")
    seg_dur = plan_scurve(0.002, LIM).duration
    tr = sample_path(sq, LIM, rate)
    t = np.arange(tr.n_ticks) / rate
    for i in range(1, 4):
        t_c = i * seg_dur
        k = int(np.argmin(np.abs(t - t_c)))
        dt = abs(t[k] - t_c)
        assert tr.path_speed[k] <= 0.5 * LIM.jerk * dt**2 * (1 + 1e-6) + 1e-15
    assert np.allclose(np.linalg.norm(tr.tangent, axis=1), 1.0)
    assert tr.path_speed.max() <= LIM.velocity * (1 + 1e-9)


def test_circle_kinematics_consistent() -> None:
    circ = InclinedCircle(0.005, 45.0, axis="x")
    rate = 2000.0
    tr = sample_path(circ, LIM, rate, extra_ticks=3)
    assert np.allclose(tr.position[-1], [0, 0, 0], atol=1e-18)
    assert np.allclose(np.linalg.norm(tr.velocity, axis=1), tr.path_speed, atol=1e-15)
    assert np.allclose(np.linalg.norm(tr.tangent, axis=1), 1.0)
    assert np.allclose(tr.tangent[0], [0, -math.sqrt(0.5), -math.sqrt(0.5)])
    assert np.allclose(tr.tangent[-1], tr.tangent[0])
    # velocity and acceleration are the time derivatives of position
    dt = 1.0 / rate
    v_fd = (tr.position[2:] - tr.position[:-2]) / (2 * dt)
    assert np.allclose(v_fd, tr.velocity[1:-1], atol=2e-3 * LIM.velocity)
    a_fd = (tr.velocity[2:] - tr.velocity[:-2]) / (2 * dt)
    assert np.allclose(a_fd, tr.acceleration[1:-1], atol=2e-2 * LIM.acceleration)
    # cruise: centripetal acceleration v^2 / R
    cruise = np.isclose(tr.path_speed, LIM.velocity, rtol=1e-12)
    assert cruise.sum() > 100
    a_mag = np.linalg.norm(tr.acceleration[cruise], axis=1)
    assert np.allclose(a_mag, LIM.velocity**2 / 0.0025, rtol=1e-9)
    assert np.allclose(circ.distance(tr.position), 0.0, atol=1e-15)


def test_peaks() -> None:
    tr = sample_path(Line([0, 0, 0], [0, 0.004, 0.003]), LIM, 1000.0)
    # path reaches v_max (cruise) and a_max; split 0.8 / 0.6 on y / z
    assert tr.peaks["x"] == {"velocity": 0.0, "acceleration": 0.0}
    assert tr.peaks["y"]["velocity"] == pytest.approx(0.8 * LIM.velocity, rel=1e-12)
    assert tr.peaks["z"]["velocity"] == pytest.approx(0.6 * LIM.velocity, rel=1e-12)
    assert tr.peaks["y"]["acceleration"] == pytest.approx(0.8 * LIM.acceleration, rel=1e-6)
    assert tr.peaks["z"]["acceleration"] == pytest.approx(0.6 * LIM.acceleration, rel=1e-6)
    for i, ax in enumerate("xyz"):
        assert tr.peaks[ax]["velocity"] == np.abs(tr.velocity[:, i]).max()
        assert tr.peaks[ax]["acceleration"] == np.abs(tr.acceleration[:, i]).max()


def test_trajectory_table() -> None:
    tr = sample_path(Polyline([[0, 0, 0], [0.001, 0, 0], [0.001, 0.001, 0.001]]), LIM, 5000.0)
    table = TrajectoryTable(tr)
    assert len(table) == tr.n_ticks
    for k in [0, 1, tr.n_ticks // 3, tr.n_ticks // 2, tr.n_ticks - 1]:
        p, v, a, u = table.setpoint(k)
        assert p == tuple(tr.position[k]) and v == tuple(tr.velocity[k])
        assert a == tuple(tr.acceleration[k]) and u == tuple(tr.tangent[k])
        assert all(type(x) is float for x in (*p, *v, *a, *u))
    last = table.setpoint(tr.n_ticks - 1)
    assert table.setpoint(tr.n_ticks) == last and table.setpoint(10**9) == last
    assert last[1] == (0.0, 0.0, 0.0) and last[2] == (0.0, 0.0, 0.0)
    assert np.allclose(last[0], [0.001, 0.001, 0.001])
    with pytest.raises(ValueError):
        table.setpoint(-1)


def test_check_travel() -> None:
    tr = sample_path(Line([0, 0, 0], [0, 0.0123, 0]), LIM, 1000.0)
    check_travel(tr, [0, 0, 0], [0.01, 0.013, 0.01])  # inside: no error
    with pytest.raises(ValueError) as err:
        check_travel(tr, [0, 0, 0], [0.01, 0.01, 0.01])
    assert str(err.value) == "path leaves the travel limits: y reaches 12.300 mm > 10.000 mm"
    tr2 = sample_path(Line([0, 0, 0], [-0.001, 0, 0]), LIM, 1000.0)
    with pytest.raises(ValueError) as err:
        check_travel(tr2, [-0.0005, 0, 0], [0.01, 0.01, 0.01])
    assert str(err.value) == "path leaves the travel limits: x reaches -1.000 mm < -0.500 mm"


def test_invalid_rate() -> None:
    line = Line([0, 0, 0], [0.001, 0, 0])
    for bad in (0.0, -1.0, math.nan):
        with pytest.raises(ValueError, match="rate_hz"):
            sample_path(line, LIM, bad)
    with pytest.raises(ValueError, match="extra_ticks"):
        sample_path(line, LIM, 1000.0, extra_ticks=-1)
