"""millctl as users call it: output layout, refusals, nothing partial, nothing lost."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

from mill_graph.graph import executable_path

from .conftest import HINF

MILLCTL = [str(executable_path("mill_bringup", "millctl"))]  # ament index, as ros2 run


def millctl(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(MILLCTL + list(args), cwd=cwd, capture_output=True, text=True,
                          timeout=300)


def test_run_writes_the_bag_directory_and_report_reads_it(tmp_path, scenario_file):
    scn = scenario_file("circle")
    r = millctl("run", str(scn), "--mode", "offline", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    bag = tmp_path / "bags" / "circle"
    assert sorted(p.name for p in bag.iterdir()) == ["circle.mcap", "metadata.yaml", "plots",
                                                     "summary.json"]
    assert (bag / "plots" / "circle.png").stat().st_size > 10_000
    summary = json.loads((bag / "summary.json").read_text())
    assert summary["n_ticks"] > 800 and summary["mode"] == "offline"
    rep = millctl("report", str(bag), "--json", "--no-plots", cwd=tmp_path)
    assert rep.returncode == 0, rep.stderr
    doc = json.loads(rep.stdout)  # stdout holds only the JSON document
    assert doc[0]["scenario"] == "circle"
    keys = {"x", "y", "z", "contour", "true_contour", "measured_contour"}
    assert set(doc[0]["rms_um"]) == keys
    assert set(doc[0]["max_um"]) == keys
    assert set(doc[0]["saturation_percent"]) == {"x", "y", "z"}
    assert doc[0]["rms_um"]["x"] == pytest.approx(summary["rms_um"]["x"], rel=1e-12)


def test_existing_out_is_refused_and_kept(tmp_path, scenario_file):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "keep.txt").write_text("precious")
    r = millctl("run", str(scenario_file()), "--mode", "offline", "--out", str(out),
                cwd=tmp_path)
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "refusing to overwrite" in r.stderr
    assert (out / "keep.txt").read_text() == "precious"


@pytest.mark.parametrize(("old", "new"), [
    ("feed_mm_s: 4", "feed_mm_s: -4"),
    ("diameter_mm: 1", "diameter_mm: 200"),
    ("gain_unit", "gain_unit"),  # replaced below by an unsamplable PID
])
def test_bad_input_leaves_no_partial_bag_and_keeps_the_old_one(tmp_path, scenario_file, old,
                                                               new):
    scn = scenario_file("same")
    assert millctl("run", str(scn), "--mode", "offline", "--no-plots", cwd=tmp_path
                   ).returncode == 0
    bag = tmp_path / "bags" / "same"
    before = (bag / "same.mcap").read_bytes()
    text = scn.read_text()
    if old == "gain_unit":
        text = text.replace(HINF, "controller:\n  type: ccpid\n  gain_unit: V/um\n")
    else:
        text = text.replace(old, new)
    scn.write_text(text)
    r = millctl("run", str(scn), "--mode", "offline", cwd=tmp_path)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("millctl: error: "), r.stderr
    assert (bag / "same.mcap").read_bytes() == before
    assert sorted(p.name for p in (tmp_path / "bags").iterdir()) == ["same"]


def test_unknown_scenario_and_help(tmp_path):
    r = millctl("run", "no_such_scenario", "--mode", "offline", cwd=tmp_path)
    assert r.returncode == 2 and "unknown scenario 'no_such_scenario'" in r.stderr
    assert "thesis_hinf" in r.stderr
    assert not (tmp_path / "bags").exists()
    for sub in ("run", "report", "thesis", "synth"):
        h = millctl(sub, "--help", cwd=tmp_path)
        assert h.returncode == 0 and "usage: millctl" in h.stdout
    # without --mode, run runs the node graph (the README's way to run)
    from mill_cli.cli import build_parser

    assert build_parser().parse_args(["run", "thesis_hinf"]).mode == "graph"


def test_synth_writes_a_controller_file_that_a_scenario_runs(tmp_path, scenario_file):
    out = tmp_path / "k.yaml"
    r = millctl("synth", "--axes", "xyz", "--out", str(out), "--json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    for a in "xyz":
        ax = doc["axes"][a]
        assert ax["achieved_norm"] <= ax["gamma"] * 1.01
        assert ax["gamma"] >= ax["gamma_opt"]
        assert ax["phase_margin_deg"] > 30
    assert doc["axes"]["z"]["gamma"] / doc["axes"]["z"]["gamma_opt"] < 1.002
    again = millctl("synth", "--out", str(out), cwd=tmp_path)
    assert again.returncode == 2 and "--force" in again.stderr
    scn = scenario_file("synth", controller=f"controller:\n  type: hinf\n  file: {out}\n")
    run = millctl("run", str(scn), "--mode", "offline", "--json", "--no-plots", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert 0.5 < json.loads(run.stdout)["rms_um"]["y"] < 60
