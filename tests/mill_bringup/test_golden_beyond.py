"""Golden figures of the rows beyond the source, run offline, and their goals.

Every RMS and max figure (um) and saturation share (%) of each new scenario is held here at
full precision and asserted to 1e-6 relative; the results' table prints them (two decimals,
four below 1 um) and is checked to that precision. The sibling test_golden.py holds the
source's four rows. When a figure moves on purpose: rerun `millctl thesis --mode offline`,
update docs/results.md and the values below, and say why in the commit message.
"""

from __future__ import annotations

import pytest

from mill_cli.runs import BEYOND_SCENARIOS
from mill_sim.metrics import run_metrics
from mill_sim.offline import simulate
from mill_sim.report import format_table
from mill_sim.scenario import load_scenario

from .conftest import DOCS, benchmark_rows

# ruff: noqa: E501
REL = 1e-6
KEYS = ("x", "y", "z", "contour", "measured_contour", "true_contour")

GOLDEN: dict[str, dict[str, dict[str, float]]] = {
    "thesis_hinf_ff": {
        "rms_um": {"x": 0.003026213501067334, "y": 0.0029924503230471253, "z": 0.0030000628190997554, "contour": 0.003835104291805626, "true_contour": 0.0010701902858327361, "measured_contour": 0.003835104284107396},
        "max_um": {"x": 0.00843787639201495, "y": 0.007477905189761779, "z": 0.007192105861385245, "contour": 0.010236039008029172, "true_contour": 0.004246702349742331, "measured_contour": 0.010236039045020962},
        "saturation_percent": {"x": 0.0, "y": 0.0, "z": 0.0},
    },
    "thesis_hinf_ff_disturbed": {
        "rms_um": {"x": 30.20242323290612, "y": 41.25099073299595, "z": 39.95668260809015, "contour": 45.73537632645701, "true_contour": 77.570711664847, "measured_contour": 45.691399444327054},
        "max_um": {"x": 42.725543370982294, "y": 58.352420150303665, "z": 67.93614038006412, "contour": 98.10054990203164, "true_contour": 160.35734538751092, "measured_contour": 98.09938838539345},
        "saturation_percent": {"x": 0.0, "y": 0.0, "z": 25.910733470065434},
    },
    "thesis_ccpid_tuned_nocc": {
        "rms_um": {"x": 0.02438538260170867, "y": 0.018186587121278377, "z": 0.011950774311551983, "contour": 0.022059186456253273, "true_contour": 0.021687523081215434, "measured_contour": 0.022059269818330306},
        "max_um": {"x": 0.046407125757153014, "y": 0.09482714493846552, "z": 0.06878226154947621, "contour": 0.05650028726097912, "true_contour": 0.053075638481933314, "measured_contour": 0.056500819891877864},
        "saturation_percent": {"x": 0.0, "y": 0.0, "z": 0.0},
    },
    "thesis_ccpid_tuned_nocc_disturbed": {
        "rms_um": {"x": 17.967866344596107, "y": 57.36344315419896, "z": 64.66577719047392, "contour": 76.26109743483498, "true_contour": 122.21766987940958, "measured_contour": 76.2422954278185},
        "max_um": {"x": 36.02001491308076, "y": 81.3990769834587, "z": 97.7751757571168, "contour": 109.34558861128666, "true_contour": 224.7095898253629, "measured_contour": 109.34076647714336},
        "saturation_percent": {"x": 0.0, "y": 0.0, "z": 57.83767946088485},
    },
    "thesis_ccpid_tuned": {
        "rms_um": {"x": 0.023813580969079286, "y": 0.018055482443839622, "z": 0.011957230455592088, "contour": 0.02141277170646919, "true_contour": 0.02102645481164867, "measured_contour": 0.02141285431050955},
        "max_um": {"x": 0.04495942548851702, "y": 0.09341590702954941, "z": 0.06878226154947621, "contour": 0.05426858359009094, "true_contour": 0.051779143229096054, "measured_contour": 0.05426926798940253},
        "saturation_percent": {"x": 0.0, "y": 0.0, "z": 0.0},
    },
    "thesis_ccpid_tuned_disturbed": {
        "rms_um": {"x": 17.355338919551336, "y": 54.143974206135894, "z": 64.78366308098576, "contour": 74.0135192725796, "true_contour": 118.97684073201061, "measured_contour": 73.99470484214218},
        "max_um": {"x": 31.695108661939894, "y": 77.56044640887619, "z": 97.21570135874376, "contour": 109.38539703633633, "true_contour": 216.36289484177078, "measured_contour": 109.37695632936126},
        "saturation_percent": {"x": 0.0, "y": 0.0, "z": 57.88651235472214},
    },
    "thesis_hinf_cc": {
        "rms_um": {"x": 51.743550767068264, "y": 17.03954274577171, "z": 17.561724632609238, "contour": 12.128124089956602, "true_contour": 11.462077486600228, "measured_contour": 11.462092898615348},
        "max_um": {"x": 117.25286544185141, "y": 32.317281988763305, "z": 31.53013742925449, "contour": 31.758595061690166, "true_contour": 29.971663367005977, "measured_contour": 29.977064426379858},
        "saturation_percent": {"x": 0.0, "y": 0.0, "z": 0.0},
    },
    "thesis_hinf_cc_disturbed": {
        "rms_um": {"x": 61.91230496740094, "y": 45.56275331460064, "z": 43.91183466562741, "contour": 44.347132053564145, "true_contour": 82.56152820783855, "measured_contour": 44.37351037167851},
        "max_um": {"x": 173.09421195645754, "y": 93.70103573665892, "z": 93.41614038006415, "contour": 101.95334756983512, "true_contour": 166.50911394796915, "measured_contour": 100.70265920076116},
        "saturation_percent": {"x": 0.0, "y": 0.0, "z": 30.82332259009669},
    },
    "contour_best": {
        "rms_um": {"x": 0.0030708849608689606, "y": 0.0030469755116327196, "z": 0.003043442070641708, "contour": 0.003955619376331232, "true_contour": 0.0012893755334677688, "measured_contour": 0.003955619393615151},
        "max_um": {"x": 0.009709942833346632, "y": 0.0077340101705715425, "z": 0.008118200747059268, "contour": 0.010543197404360242, "true_contour": 0.004848341616978993, "measured_contour": 0.010543197768390217},
        "saturation_percent": {"x": 0.0, "y": 0.0, "z": 0.0},
    },
    "contour_best_disturbed": {
        "rms_um": {"x": 5.824678875790301, "y": 4.073054437424982, "z": 7.583762422696947, "contour": 6.040768731657078, "true_contour": 84.6856341083468, "measured_contour": 6.036514242071599},
        "max_um": {"x": 29.699999996358816, "y": 44.13589255650988, "z": 42.68674663693768, "contour": 30.160060893878143, "true_contour": 174.10652339993285, "measured_contour": 29.52103489203575},
        "saturation_percent": {"x": 0.0, "y": 0.0, "z": 64.28362144740697},
    },
    "contour_adaptive_disturbed": {
        "rms_um": {"x": 1.9532138954459226, "y": 2.8345973712748855, "z": 2.9158973515473767, "contour": 2.3019811554512795, "true_contour": 86.3846117669401, "measured_contour": 2.3025569728912285},
        "max_um": {"x": 24.939999992618752, "y": 36.67589255650988, "z": 31.121459444592407, "contour": 25.318841034757526, "true_contour": 173.58136595189828, "measured_contour": 24.88481899799639},
        "saturation_percent": {"x": 0.0, "y": 0.0, "z": 14.063873425139173},
    },
}


@pytest.fixture(scope="module")
def beyond_runs() -> dict[str, dict]:
    """name -> metrics of the offline runs of every new row (about 10 s)."""
    out = {}
    for name in BEYOND_SCENARIOS:
        scn = load_scenario(name)
        m = run_metrics(simulate(scn).to_run_data(), scn.path)
        m["beyond_source"] = True
        out[name] = m
    return out


def test_every_new_row_is_held_here():
    assert sorted(GOLDEN) == sorted(BEYOND_SCENARIOS)


@pytest.mark.parametrize("name", list(GOLDEN))
def test_every_figure_equals_its_golden_value(beyond_runs, name):
    m = beyond_runs[name]
    assert m["faults"] == []
    for group in ("rms_um", "max_um", "saturation_percent"):
        for key, want in GOLDEN[name][group].items():
            assert m[group][key] == pytest.approx(want, rel=REL, abs=1e-12), f"{name} {group} {key}"


def test_the_goals_of_the_best_controller(beyond_runs):
    """Nominal Ec <= 0.01 um; disturbed Ec <= 6.5 um, as Ec and as the RMS distance of the
    measured position to the path (the floor of a bounded input is 5.1 um)."""
    nominal, disturbed = beyond_runs["contour_best"], beyond_runs["contour_best_disturbed"]
    assert nominal["rms_um"]["contour"] <= 0.01
    assert nominal["rms_um"]["measured_contour"] <= 0.01
    assert disturbed["rms_um"]["contour"] <= 6.5
    assert disturbed["rms_um"]["measured_contour"] <= 6.5
    # the study's best was 8.3; the published H-infinity 54.6
    assert disturbed["rms_um"]["contour"] < 8.3


def test_readme_prints_every_new_row():
    rows = benchmark_rows("beyond")
    assert sorted(rows) == sorted(GOLDEN)
    for name, printed in rows.items():
        g = GOLDEN[name]
        want = [g["rms_um"][k] for k in KEYS]
        fmt = [f"{v:.4f}" if 0 < v < 0.995 else f"{v:.2f}" for v in want]
        assert printed[:6] == fmt, name
        assert printed[6:] == [f"{g['saturation_percent'][a]:.2f}" for a in "xyz"], name


def test_readme_rows_are_what_the_report_prints(beyond_runs):
    table = format_table([beyond_runs[n] for n in BEYOND_SCENARIOS])
    text = DOCS.read_text()
    for line in table.splitlines()[3:]:
        assert line.rstrip() in text, line
