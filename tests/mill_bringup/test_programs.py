"""Part programs end to end: `millctl run PART.ngc`, `path: {type: gcode}` scenarios, the
program in the bag, refusals (one line, exit 2, nothing written), the four cut scenarios
(short: a feed override), graph bags equal to offline bags with the cutting load."""

from __future__ import annotations

import json
import subprocess
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from mill_bag.bagio import compare_bags, read_run
from mill_cli import cli
from mill_common import contract as c
from mill_common.config import ConfigError
from mill_graph import graph
from mill_sim.offline import simulate
from mill_sim.part_metrics import part_metrics
from mill_sim.part_table import CUT_SCENARIOS, format_cuts
from mill_sim.scenario import (
    load_scenario,
    parse_scenario,
    program_of_scenario_text,
    scenario_path,
)

from .conftest import DOCS

MILLCTL = str(graph.executable_path("mill_bringup", "millctl"))
REPO = Path(__file__).resolve().parents[2]

SMALL = """\
( a 0.6 mm circle in the YZ plane, as the chapter 4 programs but small and fast )
G21 G90 G19 G64 P0.001
S35000 M3
G0 X0.02 Y0 Z0
G1 X-0.05 F60
G2 Y0 Z0 J0.3 K0
G0 X0.02
M30
"""


def millctl(*args: str, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([MILLCTL, *args], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout)


def test_run_a_program_file_with_the_program_default_scenario(tmp_path: Path) -> None:
    part = tmp_path / "small.ngc"
    part.write_text(SMALL)
    r = millctl("run", str(part), "--mode", "offline", "--no-plots", "--json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary["scenario"] == "small"
    part_keys = summary["part"]
    assert part_keys["kind"] == "circle"
    assert 590 < part_keys["diameter_um"] < 600  # published H-inf: the axes lag inwards
    bag = tmp_path / "bags" / "small"
    run = read_run(bag)
    program = program_of_scenario_text(run.scenario_text)
    assert program is not None and program.text == part.read_text()  # the bag carries it
    report = millctl("report", str(bag), "--json", "--no-plots", cwd=tmp_path)
    assert report.returncode == 0, report.stderr
    (again,) = json.loads(report.stdout)
    assert again["part"]["diameter_um"] == pytest.approx(part_keys["diameter_um"], rel=1e-12)
    text = millctl("report", str(bag), "--no-plots", cwd=tmp_path).stdout
    assert "Part (circle: fitted diameter" in text and "small" in text


@pytest.mark.parametrize("body, line, message", [
    ("G21\nG0 G1 X1 F10\n", 2, "two motion words in one block (G0 and G1)"),
    ("G21\nG1 X1\n", 2, "G1 before any F (feed)"),
    ("G21\nG1 X1 F10\nG2 X3 Y0 I0.5\n", 3, "arc end point is off its circle"),
    ("G21 F10\nG1 X1\nG1 X30\n", 3, "motion leaves the travel limits: x reaches 30.000 mm > "
                                    "25.000 mm"),
    ("G21 F10\nG2 X0 Y0 I0 J13\n", 2, "motion leaves the travel limits: y reaches 26.000 mm"),
    ("G21\nG81 X1\n", 2, "canned cycle (G81) is not supported"),
    ("G21\nG1 X#1 F1\n", 2, "parameters and expressions"),
    ("G21\nG41 D1 X2\n", 2, "cutter radius compensation (G41) is not supported"),
    ("G21\nG0 X" + "9" * 400 + "\n", 2, "number out of range in 'X9999"),
    ("G21\nF60 G1 X0.1\nG4 P" + "9" * 400 + "\n", 3, "number out of range in 'P9999"),
    ("G21\nF60 G1 X0.1\nG4 P500\n", 3, "G4 P500 is a dwell of 500 s (P is in seconds"),
])
def test_bad_programs_give_one_line_and_exit_2_and_write_nothing(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture,
        body: str, line: int, message: str) -> None:
    part = tmp_path / "bad.ngc"
    part.write_text(body)
    monkeypatch.chdir(tmp_path)
    assert cli.main(["run", str(part), "--mode", "offline", "--no-plots"]) == 2
    out = capsys.readouterr()
    lines = out.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"millctl: error: bad.ngc:{line}: ")
    assert message in lines[0] and out.out == ""
    assert not (tmp_path / "bags").exists()


CAM_HEADER = "G90 G94 G17 G21 G40 G49 G80 G54\n"


def test_the_cam_header_runs_and_each_note_is_printed_once(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture) -> None:
    part = tmp_path / "cam.ngc"
    part.write_text(CAM_HEADER + "S20000 M3 M8\nG1 X0.2 F60\nG94 G54 M8\nG1 X0.4\nM9 M5\n"
                    "M2\n")
    monkeypatch.chdir(tmp_path)
    assert cli.main(["run", str(part), "--mode", "offline", "--no-plots", "--json"]) == 0
    out = capsys.readouterr()
    notes = [ln for ln in out.err.splitlines() if ln.startswith("note: ")]
    assert [n.split(":")[1:3] for n in notes] == [
        [" cam.ngc", "1"]] * 5 + [[" cam.ngc", "2"], [" cam.ngc", "6"]]
    words = [n.split(": ", 2)[2].split()[0] for n in notes]
    assert words == ["G94", "G40", "G49", "G80", "G54", "M8", "M9"]  # each once
    assert json.loads(out.out)["scenario"] == "cam"


def test_a_long_dwell_runs_only_when_allowed_and_the_bag_keeps_the_permission(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture) -> None:
    part = tmp_path / "dwell.ngc"
    part.write_text("G21\nG1 X0.1 F60\nG4 P61\nM2\n")
    monkeypatch.chdir(tmp_path)
    assert cli.main(["run", str(part), "--mode", "offline", "--no-plots"]) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert line.startswith("millctl: error: dwell.ngc:3: G4 P61 is a dwell of 61 s (P is in "
                           "seconds, as in LinuxCNC; a Fanuc P is in milliseconds)")
    assert not (tmp_path / "bags").exists()
    assert cli.main(["run", str(part), "--mode", "offline", "--no-plots",
                     "--allow-long-dwell"]) == 0
    run = read_run(tmp_path / "bags" / "dwell")
    program = program_of_scenario_text(run.scenario_text)  # what the nodes read
    assert program is not None and program.moves[-1].dwell_s == 61.0
    # a scenario says it in its path; without it the same program is refused at its line
    text = (REPO / "src/mill_bringup/scenarios/program_default.yaml").read_text().replace(
        "file: ../parts/circle_5mm.ngc", f"file: {part}")
    (tmp_path / "s.yaml").write_text(text)
    with pytest.raises(ConfigError, match=r"^dwell.ngc:3: G4 P61 is a dwell of 61 s"):
        load_scenario(str(tmp_path / "s.yaml"))
    (tmp_path / "s.yaml").write_text(text.replace("origin_mm: [0, 0, 0]",
                                                  "origin_mm: [0, 0, 0]\n  allow_long_dwell: true"))
    assert load_scenario(str(tmp_path / "s.yaml")).n_ticks > 61_000


def test_binary_file_and_missing_program_are_refused(tmp_path: Path) -> None:
    part = tmp_path / "bin.ngc"
    part.write_bytes(b"G21\n\x00\x01\xff\xfe")
    r = millctl("run", str(part), "--mode", "offline", cwd=tmp_path)
    assert r.returncode == 2
    assert r.stderr.strip() == "millctl: error: bin.ngc:2: not a text file (not UTF-8)"
    r = millctl("run", str(tmp_path / "none.ngc"), "--mode", "offline", cwd=tmp_path)
    assert r.returncode == 2 and "program not found" in r.stderr
    assert not (tmp_path / "bags").exists()


def test_feed_above_the_limit_is_clipped_with_a_warning(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture) -> None:
    part = tmp_path / "fast.ngc"
    part.write_text("G21 G90\nG1 X0.2 F600\nM2\n")
    monkeypatch.chdir(tmp_path)
    assert cli.main(["run", str(part), "--mode", "offline", "--no-plots"]) == 0
    assert ("warning: fast.ngc:2: F 600 mm/min is above the feed limit 120 mm/min: clipped"
            in capsys.readouterr().err)


def test_scenario_names_a_program_relative_to_itself_with_an_origin(tmp_path: Path) -> None:
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "p.ngc").write_text("G21 G90 G1 X1 Y0 Z0 F60\nM2\n")
    text = (REPO / "src/mill_bringup/scenarios/program_default.yaml").read_text().replace(
        "file: ../parts/circle_5mm.ngc", "file: p.ngc").replace(
        "origin_mm: [0, 0, 0]", "origin_mm: [0, 2, -1]")
    (tmp_path / "sub" / "s.yaml").write_text(text)
    scn = load_scenario(str(tmp_path / "sub" / "s.yaml"))
    end = scn.trajectory.setpoint(scn.n_ticks - 1)[0]
    assert end == pytest.approx((1e-3, 2e-3, -1e-3), abs=1e-15)
    # the stored text is complete: it plans the same trajectory anywhere
    again = parse_scenario(f"# mill scenario: s\n{scn.text}", "s")
    assert again.trajectory.setpoint(1234) == scn.trajectory.setpoint(1234)
    assert again.n_ticks == scn.n_ticks


def test_the_four_cut_scenarios_short(capsys: pytest.CaptureFixture) -> None:
    """The shipped cuts at 30x feed (F120, the feed limit: 8 to 10 s of machine time each),
    through the offline loop with the cutting load (bag writing is tested elsewhere)."""
    results = []
    for name in CUT_SCENARIOS:
        scn = load_scenario(name, feed_override_percent=3000)
        assert scn.input_load() is not None
        run = simulate(scn).to_run_data()
        results.append({"scenario": name,
                        "part": part_metrics(run, scn.program, scn.rate_hz,
                                             scn.tool_diameter_m)})
    res = {x["scenario"]: x["part"] for x in results}
    for name in CUT_SCENARIOS:
        assert res[name]["kind"] == ("circle" if "circle" in name else "square")
        assert res[name]["oscillation_hz"] > 1.0
    hinf_c, pid_c = res["cut_circle_hinf"], res["cut_circle_ccpid"]
    assert -2.0 < hinf_c["diameter_error_percent"] < 0.0  # Y and Z lag: a smaller circle
    assert abs(pid_c["diameter_error_percent"]) > abs(hinf_c["diameter_error_percent"])
    assert hinf_c["outer_edge_diameter_um"] - hinf_c["inner_edge_diameter_um"] == \
        pytest.approx(2 * 500, abs=50)  # the groove of a 0.5 mm tool
    hinf_s = res["cut_square_hinf"]
    assert len(hinf_s["side_lengths_um"]) == 4
    assert abs(hinf_s["side_error_percent"]) < abs(res["cut_square_ccpid"]["side_error_percent"])
    table = format_cuts(results).splitlines()
    assert len(table) == 3 + 4 and table[3].startswith("cut_circle_ccpid")
    assert "0.40 diameter 5021" in table[3] and "1.16 sides 5047, 5058" in table[5]
    assert cli.main(["cuts", "--feed-override", "-5"]) == 2
    assert capsys.readouterr().err.strip() == "millctl: error: --feed-override: must be > 0, got -5"


def test_graph_bag_of_a_program_with_cutting_equals_offline(tmp_path: Path,
                                                            domain_id: int) -> None:
    (tmp_path / "small.ngc").write_text(SMALL)
    text = (REPO / "src/mill_bringup/scenarios/cut_circle_hinf.yaml").read_text().replace(
        "file: ../parts/circle_5mm.ngc", "file: small.ngc")
    scn = tmp_path / "cut_small.yaml"
    scn.write_text(text + "duration_s: 1.5\n")
    runs = {}
    for mode in ("offline", "graph"):
        r = millctl("run", str(scn), "--mode", mode, "--out", str(tmp_path / mode),
                    "--no-plots", "--json", "--domain-id", str(domain_id), cwd=tmp_path)
        assert r.returncode == 0, r.stderr
        runs[mode] = json.loads(r.stdout)
    topics = [t.name for t in c.tick_topics(False)] + [c.SCENARIO.name]
    assert compare_bags(tmp_path / "offline", tmp_path / "graph", topics) == []
    # the cutting load acts: without it the same run differs
    with_cut = simulate(load_scenario(str(scn)))
    scn.write_text(text.replace("force_to_volts_v_per_n: 0.1", "force_to_volts_v_per_n: 0") +
                   "duration_s: 1.5\n")
    without = simulate(load_scenario(str(scn)))
    diff = np.abs(np.array(with_cut.true) - np.array(without.true)).max(axis=0)
    assert diff[0] == 0.0 and diff[1] > 1e-10 and diff[2] > 1e-10  # across the spindle only


PartOf = Callable[..., dict]


@pytest.fixture(scope="module")
def full_cut() -> PartOf:
    """`full_cut(name, load=True)`: the part metrics of a shipped cut at its programmed
    4 mm/min (a full cut, 4-9 s CPU), with or without the cutting load (the scenario's
    `force_to_volts_v_per_n: 0`); each run once per module."""
    parts: dict[tuple[str, bool], dict] = {}

    def part(name: str, load: bool = True) -> dict:
        if (name, load) not in parts:
            path = scenario_path(name)
            text = path.read_text()
            if not load:
                assert text.count("force_to_volts_v_per_n: 0.1") == 1
                text = text.replace("force_to_volts_v_per_n: 0.1", "force_to_volts_v_per_n: 0")
            scn = parse_scenario(text, name, base_dir=path.resolve().parent)
            run = simulate(scn).to_run_data()
            parts[name, load] = part_metrics(run, scn.program, scn.rate_hz,
                                             scn.tool_diameter_m)
        return parts[name, load]

    return part


def _prose() -> str:
    return " ".join(DOCS.read_text().split())


@pytest.mark.parametrize("name", CUT_SCENARIOS)
def test_readme_cut_table_row(name: str, full_cut: PartOf) -> None:
    """The docs' `millctl cuts` rows, to their printed precision: each a full cut at
    4 mm/min (4-9 s CPU offline); for the H-infinity square also the prose's Y and Z sides
    and corner error."""
    readme = DOCS.read_text()
    table = readme[readme.index("Chapter 4 cuts (size error"):].split("```")[0]
    row = next(x for x in table.splitlines() if x.startswith(f"{name} "))
    part = full_cut(name)
    ours = format_cuts([{"scenario": name, "part": part}]).splitlines()[-1]
    assert ours == row
    if name == "cut_square_hinf":  # sides in program order: Y0 -> Y5, -> Z5, -> Y0, -> Z0
        sides = part["side_lengths_um"]
        (y_um,), (z_um,) = ({f"{v:.0f}" for v in sides[0::2]}, {f"{v:.0f}" for v in sides[1::2]})
        assert (f"(the square's Z sides {z_um} um, its Y sides {y_um} um; corners "
                f"{part['corner_error_um']:.0f} um off)") in _prose()


def test_readme_figures_of_the_cuts_without_the_load(full_cut: PartOf) -> None:
    """The cuts prose's no-load figures: the circles' oscillation without the cutting load
    (CC-PID 0.0003 um, H-infinity 0.003 um) and what the load does to the H-infinity circle
    (diameter 0.6 um smaller, roundness 2.4 um worse), each to its printed precision."""
    prose = _prose()
    pid_free = full_cut("cut_circle_ccpid", load=False)
    hinf, hinf_free = full_cut("cut_circle_hinf"), full_cut("cut_circle_hinf", load=False)
    assert (f"oscillation of the CC-PID circle ({pid_free['oscillation_um']:.4f} um with "
            "`force_to_volts_v_per_n: 0`)") in prose
    assert f"of the H-infinity one ({hinf_free['oscillation_um']:.3f} um without the load)" \
        in prose
    d_um = hinf["diameter_um"] - hinf_free["diameter_um"]
    r_um = hinf["roundness_um"] - hinf_free["roundness_um"]
    assert d_um < 0 < r_um  # the load shrinks the circle and makes it less round
    assert (f"the load moves the diameter by {-d_um:.1f} um and the roundness by "
            f"{r_um:.1f} um") in prose
