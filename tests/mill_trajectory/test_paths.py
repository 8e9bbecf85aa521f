"""Tests for the path primitives (mill_trajectory.paths)."""

import math

import numpy as np
import pytest

from mill_trajectory.paths import (
    Arc,
    InclinedCircle,
    Line,
    Polyline,
    Square,
    path_from_spec,
)

D = 0.005
R = D / 2


@pytest.mark.parametrize("axis", ["x", "y"])
@pytest.mark.parametrize("incl", [0.0, 30.0, 45.0, -60.0, 90.0])
def test_inclined_circle_geometry(axis: str, incl: float) -> None:
    start = np.array([0.001, -0.002, 0.003])
    c = InclinedCircle(D, incl, axis=axis, start=start)
    assert c.length == pytest.approx(math.pi * D, rel=1e-15)
    assert c.segments() == [c]
    s = np.linspace(0.0, c.length, 1001)
    p, dp, ddp = c.evaluate(s)
    assert np.array_equal(p[0], start) and np.array_equal(p[-1], start)
    radial = p - c.center
    assert np.allclose(np.linalg.norm(radial, axis=1), R, rtol=0, atol=1e-15)
    assert np.allclose(radial @ c.normal, 0.0, atol=1e-15)
    assert np.allclose(np.linalg.norm(dp, axis=1), 1.0, atol=1e-14)
    assert np.allclose(np.einsum("ij,ij->i", dp, radial), 0.0, atol=1e-15)
    assert np.allclose(ddp, -radial / R**2, atol=1e-12)  # curvature vector, |.| = 1/R
    # the tilt axis through start is unchanged; the plane normal is tilted by incl
    i = "xyz".index(axis)
    assert c.normal[i] == pytest.approx(0.0, abs=1e-15)
    assert c.normal[2] == pytest.approx(math.cos(math.radians(incl)), abs=1e-15)
    # distances: on the curve 0, centre R, along the normal at height h -> h
    assert np.allclose(c.distance(p[::50]), 0.0, atol=1e-15)
    assert c.distance(c.center[None])[0] == pytest.approx(R, rel=1e-12)
    h = 0.0007
    q = p[::37] + h * c.normal
    assert np.allclose(c.distance(q), h, rtol=1e-12)
    q_out = c.center + 2 * (p[::37] - c.center)  # radially outwards by R
    assert np.allclose(c.distance(q_out), R, rtol=1e-12)


def test_inclined_circle_convention_and_spans() -> None:
    c = InclinedCircle(D, 45.0, axis="x")
    # untilted start direction -Y, tilted about x: (0, -cos45, -sin45)
    _, dp, _ = c.evaluate(np.array([0.0]))
    assert np.allclose(dp[0], [0.0, -math.sqrt(0.5), -math.sqrt(0.5)], atol=1e-15)
    p, _, _ = c.evaluate(np.linspace(0.0, c.length, 20001))
    span = p.max(axis=0) - p.min(axis=0)
    assert span == pytest.approx([D, D * math.sqrt(0.5), D * math.sqrt(0.5)], rel=1e-6)
    assert np.allclose(c.center, [R, 0.0, 0.0])
    flat = InclinedCircle(D, 0.0)
    _, dp0, _ = flat.evaluate(np.array([0.0, flat.length / 4]))
    assert np.allclose(dp0, [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0]], atol=1e-15)  # CCW from +Z
    cy = InclinedCircle(D, 30.0, axis="y")
    p, _, _ = cy.evaluate(np.linspace(0.0, cy.length, 20001))
    span = p.max(axis=0) - p.min(axis=0)
    assert span == pytest.approx([D * math.cos(math.pi / 6), D, D * 0.5], rel=1e-6)
    with pytest.raises(ValueError, match="axis"):
        InclinedCircle(D, 10.0, axis="z")


def test_arc_sweep_sign_and_distance() -> None:
    ccw = Arc([0, 0, 0], [0.001, 0, 0], [0, 0, 1], 90.0)
    cw = Arc([0, 0, 0], [0.001, 0, 0], [0, 0, 1], -90.0)
    assert ccw.length == pytest.approx(0.0005 * math.pi)
    assert np.allclose(ccw.evaluate(np.array([ccw.length]))[0], [[0, 0.001, 0]], atol=1e-18)
    assert np.allclose(cw.evaluate(np.array([cw.length]))[0], [[0, -0.001, 0]], atol=1e-18)
    assert np.allclose(ccw.evaluate(np.array([0.0]))[1], [[0, 1, 0]])
    assert np.allclose(cw.evaluate(np.array([0.0]))[1], [[0, -1, 0]])
    # a point in the uncovered angular range is closest to an endpoint
    q = np.array([[0.0, -0.002, 0.0], [-0.001, 0.0, 0.0], [0.0015, 0.0015, 0.0]])
    d = ccw.distance(q)
    assert d[0] == pytest.approx(math.hypot(0.001, 0.002))
    assert d[1] == pytest.approx(math.sqrt(2) * 0.001)
    assert d[2] == pytest.approx(math.hypot(0.0015, 0.0015) - 0.001)
    with pytest.raises(ValueError, match="perpendicular"):
        Arc([0, 0, 0], [0.001, 0, 0.001], [0, 0, 1], 90.0)
    with pytest.raises(ValueError, match="sweep"):
        Arc([0, 0, 0], [0.001, 0, 0], [0, 0, 1], 400.0)


def test_line() -> None:
    ln = Line([0, 0, 0], [0.003, 0.004, 0])
    assert ln.length == pytest.approx(0.005)
    p, dp, ddp = ln.evaluate(np.array([-1.0, 0.0025, 0.005, 1.0]))
    assert np.allclose(p, [[0, 0, 0], [0.0015, 0.002, 0], [0.003, 0.004, 0], [0.003, 0.004, 0]])
    assert np.array_equal(p[2], ln.end)
    assert np.allclose(dp, [0.6, 0.8, 0.0]) and np.all(ddp == 0)
    q = np.array([[0.0015, 0.002, 0.001], [-0.003, -0.004, 0], [0.003, 0.004, 0]])
    assert np.allclose(ln.distance(q), [0.001, 0.005, 0.0])
    with pytest.raises(ValueError, match="zero-length"):
        Line([1, 2, 3], [1, 2, 3])


def test_polyline_and_square() -> None:
    sq = Square(0.005, start=(0.001, 0.0, 0.0), plane="xy")
    assert isinstance(sq, Polyline)
    assert sq.length == pytest.approx(0.02)
    segs = sq.segments()
    assert len(segs) == 4 and all(isinstance(s, Line) for s in segs)
    assert np.allclose(segs[0].end, [0.006, 0, 0]) and np.allclose(segs[1].end, [0.006, 0.005, 0])
    assert np.allclose(segs[3].end, [0.001, 0, 0])
    # at a corner exactly, the tangent is the next segment's
    p, dp, _ = sq.evaluate(np.array([0.0, 0.005, 0.01, 0.02]))
    assert np.allclose(p, [[0.001, 0, 0], [0.006, 0, 0], [0.006, 0.005, 0], [0.001, 0, 0]])
    assert np.allclose(dp, [[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]])
    q = np.array([[0.0035, 0.0025, 0.0], [0.0035, 0.0025, 0.002], [0.008, -0.001, 0.0]])
    assert np.allclose(sq.distance(q), [0.0025, math.hypot(0.0025, 0.002), math.sqrt(5e-6)])
    sq_yz = Square(0.002, plane="yz")
    assert np.allclose(sq_yz.points[2], [0, 0.002, 0.002])
    with pytest.raises(ValueError, match="zero-length"):
        Polyline([[0, 0, 0], [0.001, 0, 0], [0.001, 0, 0]])
    with pytest.raises(ValueError, match="N>=2"):
        Polyline([[0, 0, 0]])


def test_path_from_spec_builds_all_types() -> None:
    line = path_from_spec({"type": "line", "start": [0, 0, 0], "end": [0.001, 0, 0]})
    assert isinstance(line, Line) and line.length == pytest.approx(0.001)
    arc = path_from_spec(
        {
            "type": "arc",
            "center": [0, 0, 0],
            "start": [0.001, 0, 0],
            "normal": [0, 0, 1],
            "sweep_deg": 90,
        }
    )
    assert isinstance(arc, Arc) and arc.length == pytest.approx(0.0005 * math.pi)
    circ = path_from_spec({"type": "inclined_circle", "diameter": D, "inclination_deg": 45})
    assert isinstance(circ, InclinedCircle) and circ.axis == "x"
    poly = path_from_spec({"type": "polyline", "points": [[0, 0, 0], [0.001, 0, 0], [0, 0, 0]]})
    assert len(poly.segments()) == 2
    sq = path_from_spec({"type": "square", "side": 0.005, "start": [0, 0, 0], "plane": "xz"})
    assert np.allclose(sq.points[2], [0.005, 0, 0.005])


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        (
            {"type": "inclined_circle", "diamter": D, "inclination_deg": 45},
            (
                "path: unknown key 'diamter' (expected one of: axis, diameter, "
                "inclination_deg, start, type)"
            ),
        ),
        (
            {"type": "line", "start": [0, 0, 0]},
            "path: missing key 'end' for type 'line'",
        ),
        (
            {"type": "spiral"},
            (
                "path: unknown type 'spiral' (expected one of: arc, hold, inclined_circle, line, "
                "polyline, square)"
            ),
        ),
        (
            {"type": "inclined_circle", "diameter": math.nan, "inclination_deg": 45},
            "path: key 'diameter' must be finite, got nan",
        ),
        (
            {"type": "line", "start": [0, 0, math.inf], "end": [0, 0, 0]},
            "path: key 'start' must be finite, got [0, 0, inf]",
        ),
        ({"start": [0, 0, 0]}, "path: missing key 'type'"),
        (
            {"type": "square", "side": 0.001, "plane": 3},
            "path: key 'plane' must be a string, got 3",
        ),
    ],
)
def test_path_from_spec_errors(spec: dict, message: str) -> None:
    with pytest.raises(ValueError) as err:
        path_from_spec(spec)
    assert str(err.value).startswith(message)
    assert "\n" not in str(err.value)


def test_names_curve_and_square_class() -> None:
    """The names: the base class is `Curve` (pathlib owns `Path`), `Square` a class."""
    from mill_trajectory import paths

    assert not hasattr(paths, "Path")
    sq = Square(0.002, plane="yz")
    assert isinstance(sq, Polyline) and isinstance(sq, paths.Curve)
    assert repr(sq) == "Square(side=0.002, start=[0.0, 0.0, 0.0], plane='yz')"
