"""`metrics.run_metrics` on run data whose figures are known by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mill_bag.bagio import RunData
from mill_sim.metrics import run_metrics
from mill_trajectory.paths import InclinedCircle

N = 400  # ticks: a whole number of periods of every test signal below
R = 2.5e-3  # m, radius of the thesis circle


def _run(true_position: np.ndarray | None, tracking: np.ndarray, magnitude: np.ndarray,
         saturated: np.ndarray) -> RunData:
    nan3 = np.full((N, 3), np.nan)
    return RunData(
        name="known", scenario_text="", stamps_ns=np.arange(N, dtype=np.int64) * 1_000_000,
        setpoint=nan3, setpoint_velocity=nan3, tangent=nan3, measured=nan3,
        true_position=true_position, disturbance=None, effort=np.zeros((N, 3)),
        saturated=saturated, tracking=tracking, contour=nan3, contour_magnitude=magnitude,
        cc_correction=None, faults=[(5, "z", "TRAVEL_LIMIT", "z beyond 1 mm")])


def _offset_circle(path: InclinedCircle, radial: float, height: float) -> np.ndarray:
    """Points at `radial` m outside the circle and `height` m over its plane."""
    theta = np.linspace(0.0, 2 * math.pi, N, endpoint=False)
    e = np.cos(theta)[:, None] * path.e1 + np.sin(theta)[:, None] * path.e2
    return path.center + (R + radial) * e + height * path.normal


def test_known_offset_circle_gives_its_distance():
    """5 um outside a tilted circle and 12 um above its plane: 13 um everywhere."""
    path = InclinedCircle(2 * R, 45.0, "x")
    true = _offset_circle(path, 5e-6, 12e-6)
    k = np.arange(N)
    tracking = np.column_stack([np.full(N, -3e-6), 4e-6 * np.sin(2 * np.pi * k / 40),
                                np.where(k % 2 == 0, 2e-6, -2e-6)])
    magnitude = 7e-6 * np.cos(2 * np.pi * k / 100)
    saturated = np.zeros((N, 3), bool)
    saturated[:100, 2] = True
    m = run_metrics(_run(true, tracking, magnitude, saturated), path)
    assert m["n_ticks"] == N
    assert m["rms_um"]["true_contour"] == pytest.approx(13.0, rel=1e-9)
    assert m["max_um"]["true_contour"] == pytest.approx(13.0, rel=1e-9)
    assert m["rms_um"]["x"] == pytest.approx(3.0, rel=1e-12)
    assert m["max_um"]["x"] == pytest.approx(3.0, rel=1e-12)
    assert m["rms_um"]["y"] == pytest.approx(4.0 / math.sqrt(2), rel=1e-12)  # sine: A / sqrt 2
    assert m["max_um"]["y"] == pytest.approx(4.0, rel=1e-12)  # k = 10 is the crest
    assert m["rms_um"]["z"] == pytest.approx(2.0, rel=1e-12)
    assert m["rms_um"]["contour"] == pytest.approx(7.0 / math.sqrt(2), rel=1e-12)
    assert m["max_um"]["contour"] == pytest.approx(7.0, rel=1e-12)
    assert m["saturation_percent"] == {"x": 0.0, "y": 0.0, "z": 25.0}
    assert m["faults"] == [{"stamp_ns": 5, "axis": "z", "code": "TRAVEL_LIMIT",
                            "detail": "z beyond 1 mm"}]


def test_ticks_without_a_message_are_left_out():
    path = InclinedCircle(2 * R, 0.0, "x")
    true = _offset_circle(path, -2e-6, 0.0)  # 2 um inside
    true[::4] = np.nan  # no true position on a quarter of the ticks
    tracking = np.full((N, 3), 1e-6)
    tracking[1::2, 0] = np.nan
    tracking[:, 1] = np.nan  # an axis without any message
    m = run_metrics(_run(true, tracking, np.full(N, np.nan), np.zeros((N, 3), bool)), path)
    assert m["rms_um"]["true_contour"] == pytest.approx(2.0, rel=1e-9)
    assert m["rms_um"]["x"] == pytest.approx(1.0, rel=1e-12)
    for key in ("y", "contour"):
        assert math.isnan(m["rms_um"][key]) and math.isnan(m["max_um"][key])


def test_without_ground_truth_the_true_contour_is_nan():
    run = _run(None, np.zeros((N, 3)), np.zeros(N), np.zeros((N, 3), bool))
    m = run_metrics(run, None)
    assert math.isnan(m["rms_um"]["true_contour"])
    assert m["rms_um"]["x"] == 0.0
