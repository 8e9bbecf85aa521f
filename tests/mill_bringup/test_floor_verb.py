"""`millctl floor`: the floor of a scenario, any machine model, any tones, beside a run."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

from mill_graph.graph import executable_path
from mill_sim.machine_cases import get_case, write_case

MILLCTL = [str(executable_path("mill_bringup", "millctl"))]


def millctl(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(MILLCTL + list(args), cwd=cwd, capture_output=True, text=True,
                          timeout=300)


def test_the_shipped_floor_and_a_run_beside_it(tmp_path):
    """contour_best_disturbed: Z cannot afford the 75 rad/s tone (12.6 V), X and Y can;
    the README's 5.05 um in steady state, and the offline run's 6.04 um beside it."""
    run = millctl("run", "contour_best_disturbed", "--mode", "offline", "--no-plots", "--out",
                  str(tmp_path / "cbd"), cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    r = millctl("floor", "contour_best_disturbed", "--run", str(tmp_path / "cbd"), "--json",
                cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["floor_steady_um"] == pytest.approx(5.05, abs=0.005)
    assert doc["floor_um"] == pytest.approx(5.03, abs=0.005)
    assert doc["axes"]["z"]["cancel_v"] == pytest.approx(12.63, abs=0.01)
    assert doc["axes"]["x"]["rms_um"] == doc["axes"]["y"]["rms_um"] == 0.0
    assert doc["run"]["ec_um"] == pytest.approx(6.04, abs=0.005)
    assert doc["run"]["ratio_to_floor"] == pytest.approx(doc["run"]["ec_um"] / doc["floor_um"])
    assert doc["run"]["ratio_to_floor"] == pytest.approx(1.20, abs=0.005)  # the guide's
    assert doc["left_out"] == [] and len(doc["tones"]) == 1
    text = millctl("floor", "contour_best_disturbed", cwd=tmp_path)
    assert text.returncode == 0, text.stderr
    assert (f"Ec floor: {doc['floor_um']:.3f} um from rest, {doc['floor_steady_um']:.3f} um "
            "in steady state") in text.stdout


def test_another_machine_and_other_tones(tmp_path):
    """A machine file and a disturbance file replace the scenario's: a mode on Y leaves
    the floor as it is; 100 um at 40 rad/s every axis affords (no steady floor); noise is
    no tone and is listed as left out."""
    model, _ = write_case(get_case("mode_y"), tmp_path)
    r = millctl("floor", "contour_best_disturbed", "--machine", str(model), "--json",
                cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["floor_steady_um"] == pytest.approx(5.05, abs=0.01)
    dist = tmp_path / "d40.yaml"
    dist.write_text("- {type: sinusoid, amplitude_um: 100, frequency_rad_s: 40, "
                    "axes: [x, y, z]}\n- {type: noise, rms_um: 0.05, bandwidth_hz: 100}\n")
    r = millctl("floor", "contour_best_disturbed", "--disturbance", str(dist), "--json",
                cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["floor_steady_um"] == 0.0 and doc["left_out"] == ["noise"]
    assert doc["tones"][0]["frequency_rad_s"] == 40.0
    assert max(a["cancel_v"] for a in doc["axes"].values()) < 10.0


def test_bad_input_is_one_line(tmp_path):
    """A missing disturbance file, a bag of another path, a broken machine file: one line
    on stderr, exit status 2, nothing on stdout."""
    run = millctl("run", "verify_x", "--mode", "offline", "--no-plots", "--out",
                  str(tmp_path / "short"), cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    broken = tmp_path / "broken.yaml"
    broken.write_text("description: x\naxes: {x: {num: [1], den: [1, 1]}}\n")
    for args, says in ((["--disturbance", str(tmp_path / "none.yaml")], "no such file"),
                       (["--run", str(tmp_path / "short")], "not a run of this path"),
                       (["--machine", str(broken)], "broken.yaml")):
        r = millctl("floor", "contour_best_disturbed", *args, cwd=tmp_path)
        assert r.returncode == 2, (args, r.stderr)
        assert r.stdout == "" and len(r.stderr.strip().splitlines()) == 1, (args, r.stderr)
        assert says in r.stderr, (args, r.stderr)
