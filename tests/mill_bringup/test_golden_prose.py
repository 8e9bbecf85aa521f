"""Figures the README quotes in its prose, each recomputed (or taken from the golden tables,
which hold the runs' figures) and looked up in the docs' text at its printed precision.

The docs' text is compared with its line breaks folded into spaces, so a figure moved in
the code or in the text fails here. Full-precision values of the four thesis rows and the
rows beyond the source live in test_golden.py and test_golden_beyond.py.
"""

from __future__ import annotations

import math
import re
from dataclasses import replace

import numpy as np
import pytest

from mill_common.machine import load_machine_model
from mill_control.hinf import load_controller_file, shipped_controller_path
from mill_control.pid import PidGains
from mill_sim.metrics import run_metrics
from mill_sim.offline import simulate
from mill_sim.scenario import load_scenario

from .conftest import DOCS
from .test_golden import GOLDEN as GOLDEN_THESIS
from .test_golden_beyond import GOLDEN as GOLDEN_BEYOND


@pytest.fixture(scope="module")
def text() -> str:
    return " ".join(DOCS.read_text().split())


@pytest.fixture(scope="module")
def golden() -> dict[str, dict[str, dict[str, float]]]:
    return {**GOLDEN_THESIS, **GOLDEN_BEYOND}


def _phrase(text: str, phrase: str) -> None:
    assert phrase in text, f"the docs do not say: {phrase!r}"


def test_the_prose_of_the_benchmark_quotes_the_golden_figures(text, golden):
    def rms(name: str, key: str) -> float:
        return golden[name]["rms_um"][key]

    ec = {n: rms(n, "contour") for n in golden}
    # the encoder's quantisation floor the feedforward rows sit on (10 nm counts), nm RMS
    floor_nm = 10.0 / math.sqrt(12.0)
    _phrase(text, f"(10 nm counts: 10/sqrt(12) = {floor_nm:.1f} nm RMS per axis)")
    for a in "xyz":  # "tracks to the floor": 3.0 nm against 2.9, within 5 %
        assert rms("thesis_hinf_ff", a) * 1e3 == pytest.approx(floor_nm, rel=0.05), a
    _phrase(text, f"the published Ky gives {rms('thesis_hinf', 'y'):.1f} um RMS against the "
            "source's 6.60")
    sat = golden["thesis_hinf_disturbed"]["saturation_percent"]["z"]
    _phrase(text, f"In the disturbed case Kz saturates (about {sat:.0f} % of the ticks)")
    # "tracks about 1000 times better": the order of magnitude of the nominal Ec ratio
    assert round(math.log10(ec["thesis_hinf"] / ec["thesis_ccpid_tuned"])) == 3
    _phrase(text, f"(Ec {ec['thesis_ccpid_tuned_disturbed']:.0f} against "
            f"{ec['thesis_hinf_disturbed']:.0f})")
    _phrase(text, f"({ec['thesis_ccpid_tuned_nocc']:.4f} -> {ec['thesis_ccpid_tuned']:.4f} um, "
            f"{ec['thesis_ccpid_tuned_nocc_disturbed']:.0f} -> "
            f"{ec['thesis_ccpid_tuned_disturbed']:.0f} um)")
    _phrase(text, f"Ec {ec['thesis_hinf']:.1f} -> {ec['thesis_hinf_cc']:.1f} um nominal, "
            f"{ec['thesis_hinf_disturbed']:.1f} -> {ec['thesis_hinf_cc_disturbed']:.1f} um "
            f"disturbed (it trades axis error, Ex {rms('thesis_hinf', 'x'):.1f} -> "
            f"{rms('thesis_hinf_cc', 'x'):.1f} um")
    _phrase(text, f"Nominal Ec {ec['contour_best']:.4f} um (the quantisation floor); disturbed "
            f"Ec {ec['contour_best_disturbed']:.2f} um and meas Ec "
            f"{rms('contour_best_disturbed', 'measured_contour'):.2f} um")
    _phrase(text, f"over the band: Ec {ec['contour_adaptive_disturbed']:.2f} um.")
    # the floor and the ratio to it: test_disturbance_floor.py (examples/disturbance_floor.py)
    _phrase(text, f"the controller's Z error is {rms('contour_best_disturbed', 'z'):.2f} um over "
            f"the run")
    _phrase(text, f"the published H-infinity loops give {ec['thesis_hinf_disturbed']:.1f})")


def test_the_adaptive_controller_told_the_frequency(text):
    """contour_adaptive_disturbed's controller without its tracker, told the disturbance's
    60 rad/s: one offline run (about 0.5 s). Held at 75 rad/s: test_internal_model.py."""
    scn = load_scenario("contour_adaptive_disturbed")
    im = replace(scn.controller.internal_model, adaptive_band_rad_s=None, frequency_rad_s=60.0)
    told = replace(scn, controller=replace(scn.controller, internal_model=im))
    m = run_metrics(simulate(told).to_run_data(), scn.path)
    assert m["faults"] == []
    ec = m["rms_um"]["contour"]
    assert ec == pytest.approx(1.3603045648160887, rel=1e-6)
    _phrase(text, f"told 60 rad/s, {ec:.2f} um.")


def test_the_z_axis_arithmetic_of_the_disturbance(text):
    """|Gzz(jw)| of the model (um/V), the volts 100 um needs at 60 and 75 rad/s, Kz's gain
    at 75 rad/s (V/um); the input the path needs on Z: test_disturbance_floor.py."""
    z = load_machine_model().axes["z"]

    def gzz_um_per_v(w: float) -> float:
        return abs(np.polyval(z.num, 1j * w) / np.polyval(z.den, 1j * w)) * 1e6

    g75, g60 = gzz_um_per_v(75.0), gzz_um_per_v(60.0)
    _phrase(text, f"(|Gzz(j75)| = {g75:.1f} um/V needs {100 / g75:.1f} V)")
    _phrase(text, f"(Z needs {100 / g60:.2f} V at 60 rad/s, so it saturates less than at 75.)")
    kz = load_controller_file(shipped_controller_path("published_hinf"))["z"]
    kz75 = abs(kz.freqresp(np.array([75.0]))[0]) * 1e-6
    _phrase(text, f"its gain near 75 rad/s is about {kz75:.1f} V/um")


def test_one_revolution_of_the_thesis_circle(text):
    scn = load_scenario("thesis_hinf")
    duration_s = len(scn.trajectory.position) / scn.rate_hz
    _phrase(text, f"one revolution of the 5 mm circle in {duration_s:.1f} s")


def test_the_source_pid_gains_read_as_volts_per_micrometre(text):
    """Continuous X loop of thesis_ccpid's gains read as V/um (kp = 1e6 V/m): its gain
    crossover, the highest frequency where |L(jw)| >= 1 (rad/s, one significant digit)."""
    x = load_machine_model().axes["x"]
    mm = load_scenario("thesis_ccpid").controller.axes["x"]  # read as V/mm, in V/m
    g = PidGains(mm.kp * 1e3, mm.ki * 1e3, mm.kd * 1e3, mm.n)  # the same numbers as V/um
    w = np.logspace(0.0, 8.0, 80001)
    s = 1j * w
    loop = (np.polyval(x.num, s) / np.polyval(x.den, s)
            * (g.kp + g.ki / s + g.kd * g.n * s / (s + g.n)))
    wc = float(w[np.nonzero(np.abs(loop) >= 1.0)[0][-1]])
    _phrase(text, f"the source's gains put the X loop crossover near {wc / 1e4:.0f}e4 rad/s")


def test_the_prose_of_the_cuts_quotes_the_cuts_table(text):
    """The cut figures of the prose equal the README's `millctl cuts` table at their printed
    precision (the table's rows are recomputed in test_programs.py)."""
    block = DOCS.read_text().split("Chapter 4 cuts (size error", 1)[1].split("```", 1)[0]
    rows: dict[str, tuple[float, float, float, float]] = {}  # size um, error %, osc Hz, osc um
    for line in block.splitlines():
        m = re.match(r"(cut_\w+)\s+(\S+)\s+(\S+)\s.*?\s(\d+\.\d{2})\s+(\d+\.\d{4})\s", line)
        if m:
            size, err, hz, amp = (float(v) for v in m.groups()[1:])
            rows[m.group(1)] = (size, err, hz, amp)
    assert len(rows) == 4
    ccpid_c, hinf_c = rows["cut_circle_ccpid"], rows["cut_circle_hinf"]
    _phrase(text, f"Our CC-PID cuts are far off ({ccpid_c[1]:.1f} % and "
            f"{rows['cut_square_ccpid'][1]:.1f} %)")
    _phrase(text, f"The cutting load excites a {ccpid_c[2]:.0f} Hz, {ccpid_c[3]:.0f} um "
            "oscillation of the CC-PID circle")
    _phrase(text, f"and {hinf_c[3]:.2f} um at {hinf_c[2]:.1f} Hz of the H-infinity one")
    _phrase(text, f"(the square's Z sides {rows['cut_square_hinf'][0]:.0f} um")
