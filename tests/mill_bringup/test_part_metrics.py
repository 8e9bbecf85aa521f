"""Part metrics (mill_sim.part_metrics) on synthetic bags with known diameter and sides:
real bags written by the offline writer, read back as `millctl report --json` reads them."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from mill_common.console import finite_or_none
from mill_sim.offline import TickLog, write_bag
from mill_sim.part_metrics import PART_KEYS, fit_circle, fit_line, oscillation
from mill_sim.report import metrics_of_bag
from mill_sim.scenario import parse_scenario

OSC_HZ, OSC_M = 30.0, 0.5e-6
REPO = Path(__file__).resolve().parents[2]


def _synthetic_bag(path: Path, scenario: str, cut) -> None:
    """A bag of the shipped `scenario` (its real setpoints, at 150x the program's feed on a
    machine with 5x the feed limit: 2 s of motion) whose tool positions are `cut(k, sp)`."""
    text = (REPO / "src/mill_bringup/scenarios" / f"{scenario}.yaml").read_text()
    for slow, fast in (("feed_mm_min: 120", "feed_mm_min: 600"),
                       ("rapid_mm_min: 120", "rapid_mm_min: 600"),
                       ("acceleration_mm_s2: 5", "acceleration_mm_s2: 50"),
                       ("jerk_mm_s3: 50", "jerk_mm_s3: 2000"),
                       ("origin_mm: [0, 0, 0]", "origin_mm: [0, 0, 0]\n  "
                                                "feed_override_percent: 15000")):
        assert slow in text
        text = text.replace(slow, fast)
    (path.parent / f"{scenario}.yaml").write_text(text)
    scn = parse_scenario(text, scenario, base_dir=REPO / "src/mill_bringup/scenarios")
    log = TickLog(scn)
    for k in range(scn.n_ticks):
        pos, vel, acc, tan = scn.trajectory.setpoint(k)
        true = tuple(cut(k, np.array(pos), np.array(tan)))
        err = tuple(float(x) for x in np.array(true) - np.array(pos))
        log.true.append(true)
        log.measured.append(true)
        log.disturbance.append((0.0, 0.0, 0.0))
        log.setpoint.append((pos, vel, acc, tan))
        log.contour.append((err, err, float(np.linalg.norm(err))))
        log.commands.append(((0.0, False),) * 3)
    write_bag(path, log)


def _report(bag: Path) -> dict:
    """The part section as `millctl report --json` prints it (in this process)."""
    _, m = metrics_of_bag(bag)
    return json.loads(json.dumps(finite_or_none(m)))["part"]


def test_circle_of_known_diameter_roundness_edges_and_oscillation(tmp_path: Path) -> None:
    """The programmed 5 mm circle cut at 5021 um (the source's PID figure) with a 0.5 um,
    30 Hz radial oscillation."""
    center = np.array([0.0, 2.5e-3, 0.0])  # circle_5mm.ngc: Y2.5 Z0 in the YZ plane

    def cut(k: int, sp: np.ndarray, tan: np.ndarray) -> np.ndarray:
        rel = sp - center
        r = math.hypot(rel[1], rel[2])
        if sp[0] > -150e-6 + 1e-9 or abs(r - 2.5e-3) > 1e-9:
            return sp
        wobble = OSC_M * math.sin(2 * math.pi * OSC_HZ * k / 1000.0)
        return center + rel * (5021e-6 / 2 + wobble) / r

    _synthetic_bag(tmp_path / "c", "cut_circle_hinf", cut)
    part = _report(tmp_path / "c")
    assert part["kind"] == "circle"
    assert part["diameter_um"] == pytest.approx(5021.0, abs=0.05)  # the wobble: 0.02 um
    assert part["diameter_error_percent"] == pytest.approx(0.42, abs=1e-3)
    assert part["roundness_um"] == pytest.approx(2 * OSC_M * 1e6, rel=0.01)
    # the groove of the scenario's 0.5 mm tool: its edges 250 um out and in, widened by no
    # more than the wobble's crests
    assert 5521.0 - 0.05 < part["outer_edge_diameter_um"] < 5521.0 + 1.0
    assert 4521.0 - 1.0 < part["inner_edge_diameter_um"] < 4521.0 + 0.05
    assert part["oscillation_hz"] == pytest.approx(OSC_HZ, abs=0.2)
    assert part["oscillation_um"] == pytest.approx(0.5, rel=0.1)


def test_square_of_known_sides_and_corner_error(tmp_path: Path) -> None:
    """The programmed square cut 47 um and 58 um long in Y and Z (the source's PID sides
    5047 and 5058 um), corners off the blended path by up to 3 um."""
    def cut(k: int, sp: np.ndarray, tan: np.ndarray) -> np.ndarray:
        if sp[0] > -200e-6 + 1e-9:
            return sp
        out = sp.copy()
        out[1] = sp[1] * 5047 / 5000
        out[2] = sp[2] * 5058 / 5000
        return out

    _synthetic_bag(tmp_path / "s", "cut_square_hinf", cut)
    part = _report(tmp_path / "s")
    assert set(PART_KEYS) <= set(part) and part["diameter_um"] is None
    assert part["kind"] == "square"
    assert sorted(part["side_lengths_um"]) == pytest.approx([5047, 5047, 5058, 5058], abs=1e-6)
    assert part["side_error_percent"] == pytest.approx(1.16, abs=1e-9)
    # at the far corner (5, 5) mm the scaling moves the path by (47, 58) um
    assert part["corner_error_um"] == pytest.approx(math.hypot(47, 58), rel=0.05)


def test_fits_and_spectrum_on_known_geometry() -> None:
    th = np.linspace(0, 1.5 * math.pi, 500)  # a partial arc fits as well
    c, r = fit_circle(np.column_stack([3 + 2 * np.cos(th), -1 + 2 * np.sin(th)]))
    assert c == pytest.approx([3, -1], abs=1e-12) and r == pytest.approx(2, rel=1e-12)
    p, d = fit_line(np.column_stack([np.linspace(0, 1, 50), 0.5 + 0.25 * np.linspace(0, 1, 50)]))
    assert abs(d[1] / d[0]) == pytest.approx(0.25, rel=1e-12)
    t = np.arange(4000) / 1000.0
    x = np.column_stack([1e-6 * np.sin(2 * math.pi * 47 * t) + 5e-6 * t, 0 * t, 0 * t])
    f, a = oscillation(x, 1000.0)  # a drift does not count: only a peak above 1 Hz does
    assert f == pytest.approx(47, abs=0.25) and a == pytest.approx(1e-6, rel=0.05)
