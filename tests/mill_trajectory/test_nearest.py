"""Distances to paths of many parts (nearest.PartSet, helix.Helix), exact programmed bounds
(ProgramTrajectory.piece_bounds): results as the brute force gives them, memory and time
that follow the path's and the points' sizes."""

from __future__ import annotations

import math
import time
import tracemalloc

import numpy as np
import pytest

from mill_trajectory.gcode import parse_program
from mill_trajectory.helix import Helix
from mill_trajectory.nearest import PartSet
from mill_trajectory.paths import Arc, Line, Polyline
from mill_trajectory.pieces import MotionLimits
from mill_trajectory.program_path import ProgramPath
from mill_trajectory.streaming import plan_program

LIM = MotionLimits(2e-3, 2e-3, 5e-3, 5e-2)


def _random_helix(rng: np.random.Generator, turns: float) -> Helix:
    n = rng.normal(size=3)
    n /= np.linalg.norm(n)
    e = np.cross(n, rng.normal(size=3))
    e /= np.linalg.norm(e)
    r = 10 ** rng.uniform(-5, -3)
    c = rng.normal(size=3) * 1e-3
    return Helix(c, c + r * e, n, rng.choice([-1, 1]) * 2 * math.pi * turns,
                 rng.normal() * r * rng.uniform(0.05, 10))


def _dense_distance(h: Helix, pts: np.ndarray, step_rad: float = 1e-3) -> np.ndarray:
    """Brute force: the nearest of chords every step_rad, each measured exactly."""
    tau = np.linspace(0.0, h.turn, math.ceil(h.turn / step_rad) + 1)
    return Polyline(h._at(tau)).distance(pts)


def test_helix_distance_is_the_true_minimum():
    rng = np.random.default_rng(7)
    for _ in range(4):
        h = _random_helix(rng, rng.uniform(1, 5))
        s = rng.uniform(-0.1, 1.1, 300) * h.length
        pts = h.evaluate(s)[0] + rng.normal(size=(300, 3)) * h.radius * rng.choice(
            [1e-4, 0.1, 1.0, 5.0], size=(300, 1))
        d = h.distance(pts)
        ref = _dense_distance(h, pts)
        # the chords are within R (1 - cos(step / 2)) of the helix
        assert np.max(np.abs(d - ref)) <= h.radius * (1 - math.cos(5e-4)) + 1e-15
        on = h.evaluate(rng.uniform(0, h.length, 50))[0]
        assert np.max(h.distance(on)) < 1e-12 * max(h.length, 1.0)


def test_helix_evaluates_unit_tangents_and_its_ends():
    h = Helix([0, 0, 0], [1e-3, 0, 0], [0, 0, 1], -2 * math.pi * 3.25, -3e-4)
    p, dp, ddp = h.evaluate(np.linspace(0, h.length, 101))
    assert np.allclose(np.linalg.norm(dp, axis=1), 1.0, rtol=1e-14)
    assert np.allclose(p[0], [1e-3, 0, 0]) and np.allclose(p[-1], h.end)
    assert h.end == pytest.approx([0.0, -1e-3, -3e-4], abs=1e-15)  # 3.25 turns clockwise
    step = 1e-9
    fd = (h.evaluate(np.array([0.5 * h.length + step]))[0]
          - h.evaluate(np.array([0.5 * h.length - step]))[0]) / (2 * step)
    assert fd[0] == pytest.approx(h.evaluate(np.array([0.5 * h.length]))[1][0], abs=1e-6)
    lo, hi = h.box()
    assert np.all(p >= lo - 1e-15) and np.all(p <= hi + 1e-15)


def test_a_helix_of_a_million_turns_is_small_and_measured_at_once():
    tracemalloc.start()
    prog = parse_program("G21 G90 G17\nG1 X0 Y0 Z0 F60\nG2 X0 Y0 Z-0.1 I0.05 J0 P1000000\n")
    path = ProgramPath(prog)
    t0 = time.monotonic()
    d = path.distance(np.array([[0.05e-3, 0.05e-3, -0.05e-3], [0.0, 0.0, 1e-3],
                                [0.05e-3, 0.0, -0.05e-3]]))
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert time.monotonic() - t0 < 1.0 and peak < 5e6  # a polyline of its chords: 35 GB
    assert d[1] == pytest.approx(1e-3, rel=1e-12)  # from above: the start, straight up
    assert d[0] <= 0.5e-10  # on the cylinder: within half a pitch (1e-10 m) of a turn
    assert d[2] == pytest.approx(0.05e-3, rel=1e-9)  # on the axis: one radius away


def _random_parts(rng: np.random.Generator, n: int) -> list:
    parts: list = []
    p = np.zeros(3)
    for _ in range(n):
        kind = rng.integers(4)
        n_ax = np.eye(3)[rng.integers(3)]
        e = np.cross(n_ax, rng.normal(size=3))
        e /= np.linalg.norm(e)
        r = 10 ** rng.uniform(-5, -3)
        if kind < 2:
            q = p + rng.normal(size=3) * 10 ** rng.uniform(-6, -3)
            parts.append(Line(p, q))
        elif kind == 2:
            parts.append(Arc(p - r * e, p, n_ax, rng.uniform(-360, 360)))
        else:
            parts.append(Helix(p - r * e, p, n_ax, rng.uniform(-40, 40), rng.normal() * 1e-3))
        p = parts[-1].evaluate(np.array([parts[-1].length]))[0][0]
    return parts


def test_partset_distance_equals_the_brute_force():
    rng = np.random.default_rng(3)
    for n in (1, 7, 16, 17, 300):
        parts = _random_parts(rng, n)
        i = rng.integers(0, n, 400)
        pts = np.concatenate([parts[k].evaluate(np.array([rng.uniform(0, parts[k].length)]))[0]
                              for k in i]) + rng.normal(size=(400, 3)) * 10 ** rng.uniform(
                                  -7, -3, size=(400, 1))
        ref = np.min([p.distance(pts) for p in parts], axis=0)
        assert PartSet(parts).distance(pts) == pytest.approx(ref, rel=1e-9, abs=1e-16)


def test_distance_to_200k_collinear_moves_is_quick_and_small():
    """The programmed path of 200k collinear G64 moves against 20k points (a points x moves
    array would take 32 GB)."""
    xs = np.arange(200_001) * 1e-8
    pts3 = np.stack([xs, np.zeros_like(xs), np.zeros_like(xs)], axis=1)
    path = Polyline(pts3)
    q = np.stack([np.linspace(-1e-6, 2.1e-3, 20_000), np.full(20_000, 1e-6),
                  np.full(20_000, -1e-6)], axis=1)
    tracemalloc.start()
    t0 = time.monotonic()
    d = path.distance(q)
    took = time.monotonic() - t0
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    inside = (q[:, 0] >= 0.0) & (q[:, 0] <= 2e-3)
    assert d[inside] == pytest.approx(math.sqrt(2) * 1e-6, rel=1e-9)
    beyond = np.where(q[~inside, 0] < 0.0, q[~inside, 0], q[~inside, 0] - 2e-3)
    assert d[~inside] == pytest.approx(np.hypot(beyond, math.sqrt(2) * 1e-6), rel=1e-9)
    assert peak < 400e6 and took < 60.0  # about 100 MB and 2 s here


def test_piece_bounds_are_exact_for_lines_arcs_blends_and_helices():
    text = ("G21 G90 G17 G64 P0.01\nG1 X1 Y0 Z0 F60\nX1.5 Y0.7\nG3 X0.5 Y0.7 I-0.5 J0\n"
            "G18\nG2 X0.5 Y0.4 Z0 I0.2 K0 P3\nG19\nG3 X0.3 Y-0.1 Z0.4 J-0.25 K0.2\n"
            "G17 G1 X0 Y0 Z0\n")
    tr = plan_program(parse_program(text, "b.ngc"), LIM, 1000.0)
    lo, hi = tr.piece_bounds()
    for i in range(tr.n_pieces):
        s = np.linspace(0.0, tr._len[i], 200_001)
        p, _, _ = tr.geometry(np.full(s.size, i), s)
        assert np.all(lo[i] <= p.min(axis=0) + 1e-15) and np.all(hi[i] >= p.max(axis=0) - 1e-15)
        assert lo[i] == pytest.approx(p.min(axis=0), abs=1e-11)  # 2e5 samples: within 1e-11 m
        assert hi[i] == pytest.approx(p.max(axis=0), abs=1e-11)


def test_travel_of_a_million_turn_helix_is_checked_at_once():
    prog = parse_program("G21 G90 G17\nG1 X0 Y0 Z0 F60\nG2 X0 Y0 Z-0.1 I0.05 J0 P1000000\n",
                         "h.ngc")
    t0 = time.monotonic()
    tr = plan_program(prog, LIM, 1000.0)
    lo, hi = tr.bounds()
    assert time.monotonic() - t0 < 1.0 and tr.n_ticks > 6e8
    assert lo == pytest.approx([0.0, -0.05e-3, -0.1e-3], abs=1e-15)
    assert hi == pytest.approx([0.1e-3, 0.05e-3, 0.0], abs=1e-15)
    with pytest.raises(ValueError, match=r"^h\.ngc:3: motion leaves the travel limits: x "
                                         r"reaches 0\.100 mm > 0\.050 mm$"):
        tr.check_travel([-1, -1, -1], [0.05e-3, 1, 1])


def test_a_points_distance_does_not_depend_on_the_others_measured_with_it():
    """The offline loop measures a run in chunks, the batch loop many samples at once: each
    point's distance must be the same bits either way."""
    rng = np.random.default_rng(11)
    parts = _random_parts(rng, 200)
    pts = np.concatenate([p.evaluate(np.linspace(0, p.length, 7))[0] for p in parts])
    pts = pts + rng.normal(size=pts.shape) * 1e-6
    ps = PartSet(parts)
    whole = ps.distance(pts)
    order = rng.permutation(len(pts))
    shuffled = np.empty_like(whole)
    shuffled[order] = ps.distance(pts[order])
    one_by_one = np.array([ps.distance(p[None])[0] for p in pts[::37]])
    assert np.array_equal(whole, shuffled)
    assert np.array_equal(whole[::37], one_by_one)
