"""Golden figures: the four thesis scenarios, run offline, give exactly the README table.

Each RMS and max figure (um) and each saturation share (%) is held here at full precision
and asserted to `REL` relative; the results print two decimals, and its table is checked
against these values (and against `report.format_table`) to that printed precision. A
change of a shared core that moves any figure (a scaled metric, a different plant or law)
fails here, which byte-identity between offline and graph bags cannot catch.

When a figure moves on purpose: rerun `millctl thesis --mode offline`, update the results'
table and the values below, and say why in the commit message.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mill_control.hinf import load_controller_file, shipped_controller_path
from mill_sim.metrics import run_metrics
from mill_sim.offline import simulate
from mill_sim.report import format_table
from mill_sim.scenario import load_scenario

from .conftest import DOCS, benchmark_rows

REL = 1e-6  # relative tolerance of the golden figures (repeatable runs agree to the bit)
KEYS = ("x", "y", "z", "contour", "measured_contour", "true_contour")

GOLDEN: dict[str, dict[str, dict[str, float]]] = {
    "thesis_ccpid": {
        "rms_um": {"x": 32.89189463781497, "y": 23.027910887050183, "z": 307.06051022846424,
                   "contour": 272.8329400332355, "true_contour": 270.37920441723145,
                   "measured_contour": 270.3792435392371},
        "max_um": {"x": 74.28021843238255, "y": 42.75083602722394, "z": 464.45384643048783,
                   "contour": 445.6046694077747, "true_contour": 442.65916863622056,
                   "measured_contour": 442.6629378042666},
        "saturation_percent": {"x": 0.0, "y": 0.0, "z": 0.0},
    },
    "thesis_ccpid_disturbed": {
        "rms_um": {"x": 62.063413324207694, "y": 88.51264306698002, "z": 315.1156755564363,
                   "contour": 285.2035114622636, "true_contour": 273.1616738727645,
                   "measured_contour": 281.4974245216154},
        "max_um": {"x": 153.30847736414995, "y": 184.3350656924609, "z": 563.6286468564604,
                   "contour": 568.1287105338587, "true_contour": 456.9868610452283,
                   "measured_contour": 566.3096035523042},
        "saturation_percent": {"x": 0.0, "y": 0.0, "z": 0.0},
    },
    "thesis_hinf": {
        "rms_um": {"x": 30.5234604813757, "y": 6.437582097074577, "z": 13.819362780541937,
                   "contour": 27.025387244304476, "true_contour": 26.956149448513298,
                   "measured_contour": 26.95617529191017},
        "max_um": {"x": 51.51321035138951, "y": 9.405244728679143, "z": 20.015373954769675,
                   "contour": 49.76062320037877, "true_contour": 49.73358650193988,
                   "measured_contour": 49.7386411921549},
        "saturation_percent": {"x": 0.0, "y": 0.0, "z": 0.0},
    },
    "thesis_hinf_disturbed": {
        "rms_um": {"x": 42.9402743666869, "y": 41.75017759896285, "z": 44.3276899983797,
                   "contour": 54.59628301564024, "true_contour": 82.80921135416767,
                   "measured_contour": 54.383617304067144},
        "max_um": {"x": 94.2114668496634, "y": 67.73831400594035, "z": 87.81614038006424,
                   "contour": 131.55974627213357, "true_contour": 196.2694833904722,
                   "measured_contour": 131.50917507578072},
        "saturation_percent": {"x": 0.0, "y": 0.0, "z": 25.979099521437643},
    },
}


@pytest.fixture(scope="module")
def thesis_runs() -> dict[str, tuple]:
    """name -> (scenario, run data, metrics) of the four offline runs (about 1.5 s)."""
    out = {}
    for name in GOLDEN:
        scn = load_scenario(name)
        run = simulate(scn).to_run_data()
        out[name] = (scn, run, run_metrics(run, scn.path))
    return out


@pytest.mark.parametrize("name", list(GOLDEN))
def test_every_figure_equals_its_golden_value(thesis_runs, name):
    m = thesis_runs[name][2]
    assert m["faults"] == []
    for group in ("rms_um", "max_um", "saturation_percent"):
        for key, want in GOLDEN[name][group].items():
            got = m[group][key]
            assert got == pytest.approx(want, rel=REL, abs=0.0), f"{name} {group} {key}"


def test_readme_table_prints_the_golden_values():
    rows = benchmark_rows("ours", r"thesis_\w+")
    missing = sorted(set(rows) - set(GOLDEN))
    assert not missing, f"results rows without golden figures (add them to GOLDEN): {missing}"
    assert sorted(rows) == sorted(GOLDEN)
    for name, printed in rows.items():
        g = GOLDEN[name]
        want = [g["rms_um"][k] for k in KEYS] + [g["saturation_percent"][a] for a in "xyz"]
        assert printed == [f"{v:.2f}" for v in want], name


def test_readme_table_is_what_the_report_prints(thesis_runs):
    table = format_table([thesis_runs[n][2] for n in GOLDEN])
    text = DOCS.read_text()
    for line in table.splitlines()[3:]:
        assert line.rstrip() in text, line


def _rms_by_hand(v) -> float:
    """RMS in um with plain floats, another route than numpy's."""
    xs = [float(x) for x in v]
    return math.sqrt(math.fsum(x * x for x in xs) / len(xs)) * 1e6


def test_metric_by_an_independent_route(thesis_runs):
    """The thesis circle worked out by hand from its scenario: 5 mm diameter from the origin,
    tilted 45 deg about X: centre (2.5 mm, 0, 0), normal (0, -sin 45, cos 45); the distance
    of a point to it is hypot(height over the plane, radial distance - R)."""
    scn, run, m = thesis_runs["thesis_hinf_disturbed"]
    for i, a in enumerate("xyz"):
        assert m["rms_um"][a] == pytest.approx(_rms_by_hand(run.tracking[:, i]), rel=1e-12)
        assert m["max_um"][a] == pytest.approx(
            max(abs(float(x)) for x in run.tracking[:, i]) * 1e6, rel=1e-15)
    r = 2.5e-3
    center = np.array([r, 0.0, 0.0])
    s45 = math.sqrt(0.5)
    normal = np.array([0.0, -s45, s45])
    w = run.true_position - center
    h = w @ normal
    rho = np.linalg.norm(w - np.outer(h, normal), axis=1)
    d = np.hypot(h, rho - r)
    assert m["rms_um"]["true_contour"] == pytest.approx(_rms_by_hand(d), rel=1e-9)
    assert m["max_um"]["true_contour"] == pytest.approx(float(np.max(d)) * 1e6, rel=1e-9)
    sat = [sum(bool(s) for s in run.saturated[:, i]) / len(run.saturated) * 100 for i in range(3)]
    assert [m["saturation_percent"][a] for a in "xyz"] == pytest.approx(sat, rel=1e-12)


def test_readme_figures_of_the_benchmark_set_up(thesis_runs):
    """README: one revolution in 10.2 s (1.6 mm/s, 96 mm/min); Kz's gain near 75 rad/s is
    about 0.2 V/um (why it saturates under the 75 rad/s disturbance)."""
    scn = thesis_runs["thesis_hinf"][0]
    assert round(scn.n_ticks / scn.rate_hz, 1) == 10.2
    assert round(scn.limits.velocity * 60e3) == 96  # m/s -> mm/min
    kz = load_controller_file(shipped_controller_path("published_hinf"))["z"]
    assert round(abs(kz.freqresp(np.array([75.0]))[0]) * 1e-6, 1) == 0.2  # V/m -> V/um
