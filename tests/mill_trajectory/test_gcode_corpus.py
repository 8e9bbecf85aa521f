"""Programs in the forms CAM post-processors and LinuxCNC users write (gcode_corpus/, see
its README): each either runs (parses, plans with the `program_default` scenario's limits
inside the default machine's travel, as `millctl run PART.ngc` does) or is refused naming
its feature at its line; none is misread (the figures of several are checked). Real
third-party programs are checked the same way from a local copy when MILL_GCODE_CORPUS
names one (`REAL_PROGRAMS`)."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest

from mill_common.contract import AXES
from mill_common.machine import load_machine_model
from mill_trajectory.gcode import GcodeError, Program, parse_program
from mill_trajectory.pieces import MotionLimits
from mill_trajectory.streaming import plan_program

CORPUS = Path(__file__).resolve().parent / "gcode_corpus"
MM = 1e-3
RUNS = "runs"
TRAVEL = "travel"  # in the subset, refused by the machine's travel (stated at its line)

# file -> (outcome, line, fragment): RUNS, TRAVEL (with the line and the axis reached), or
# the line and the refusal's words naming the feature
EXPECTED: dict[str, tuple[str, int, str]] = {
    "freecad_linuxcnc_profile.ngc": (RUNS, 0, ""),
    "freecad_linuxcnc_toolchange.ngc": ("refused", 10, "unsupported word 'M6' (tool change)"),
    "freecad_linuxcnc_g55.ngc": ("refused", 6, "work offset (G55) is not supported"),
    "freecad_centroid_profile.ngc": ("refused", 4, "motion in machine coordinates (G53)"),
    "cam_header_pocket.ngc": (RUNS, 0, ""),
    "fanuc_safe_start.ngc": (RUNS, 0, ""),
    "fanuc_safe_start_g43.ngc": ("refused", 7, "tool length offset (G43) is not supported"),
    "drill_g81.ngc": ("refused", 6, "canned cycle return mode (G98) is not supported"),
    "drill_expanded.ngc": (RUNS, 0, ""),
    "cutter_comp.ngc": ("refused", 5, "cutter radius compensation (G41) is not supported"),
    "grbl_style.ngc": (RUNS, 0, ""),
    "helix_planes.ngc": (RUNS, 0, ""),
    "fanuc_dwell_ms.ngc": ("refused", 4, "G4 P500 is a dwell of 500 s (P is in seconds"),
    "g92_offset.ngc": ("refused", 4, "work offset (G92) is not supported"),
    "inch_program.ngc": (RUNS, 0, ""),
    "travel_too_far.ngc": (TRAVEL, 4, "x reaches -30.000 mm < -25.000 mm"),
    "hostile_digits.ngc": ("refused", 3, "number out of range in 'X777"),
    "arabic_digit.ngc": ("refused", 3, "non-ASCII digit U+0661"),
    "windows_crlf.ngc": (RUNS, 0, ""),
}

# Programs of public repositories, checked when MILL_GCODE_CORPUS is a directory holding
# them as OWNER/NAME/PATH (not shipped: third-party files, GPL-2.0 and LGPL-2.1).
# (owner/name, commit, path) -> (outcome, line, fragment) as EXPECTED.
LINUXCNC = ("LinuxCNC/linuxcnc", "5c41560ebbc3a40f84a5547bc6f7c5cd9278ba6b")
FREECAD_TESTS = "src/Mod/Path/PathTests/"
REAL_PROGRAMS: dict[tuple[str, str, str], tuple[str, int, str]] = {
    (*LINUXCNC, "nc_files/tort.ngc"): (TRAVEL, 75, "x reaches -31.176 mm < -25.000 mm"),
    (*LINUXCNC, "nc_files/arcspiral.ngc"): (TRAVEL, 23, "x reaches -49.476 mm"),
    (*LINUXCNC, "nc_files/3dtest.ngc"): ("refused", 6, "arc without an end point"),
    (*LINUXCNC, "nc_files/comp.ngc"): ("refused", 12, "cutter radius compensation (G42)"),
    (*LINUXCNC, "nc_files/cds.ngc"): ("refused", 11, "tool length offset (G43)"),
    (*LINUXCNC, "nc_files/hole-circle.ngc"): ("refused", 10, "canned cycle (G81)"),
    (*LINUXCNC, "nc_files/polar.ngc"): ("refused", 9, "canned cycle (G81)"),
    (*LINUXCNC, "nc_files/x-trim.ngc"): ("refused", 7, "work offset (G92)"),
    (*LINUXCNC, "nc_files/systems.ngc"): ("refused", 1, "work offset (G92.1)"),
    (*LINUXCNC, "nc_files/skeleton.ngc"): ("refused", 4, "motion in machine coordinates"),
    (*LINUXCNC, "nc_files/cone.ngc"): ("refused", 2, "move to a stored position (G28)"),
    (*LINUXCNC, "nc_files/b-index.ngc"): ("refused", 4, "unsupported word 'B0' (rotary"),
    (*LINUXCNC, "nc_files/m6demo.ngc"): ("refused", 16, "(O-word: subroutines"),
    (*LINUXCNC, "nc_files/plasmatest.ngc"): ("refused", 10, "unsupported word 'M06' (tool"),
    ("FreeCAD/FreeCAD", "ee0ec2b429fc2a32bca8504de87c3f470669bec6",
     FREECAD_TESTS + "test_linuxcnc_metric_ref.ngc"): ("refused", 13, "'M6' (tool change)"),
    ("FreeCAD/FreeCAD", "ee0ec2b429fc2a32bca8504de87c3f470669bec6",
     FREECAD_TESTS + "test_centroid_metric_ref.ngc"): ("refused", 4, "machine coordinates"),
    ("FreeCAD/FreeCAD", "8265de7b559863f96cf3b4eec198dd57ee8b435a",
     FREECAD_TESTS + "test_refactored_linuxcnc_other_way_ref.ngc"): (
        "refused", 6, "work offset (G55)"),
}

# the program_default scenario's limits (mm/min 120, 5 mm/s^2, 50 mm/s^3), in SI
LIMITS = MotionLimits(2e-3, 2e-3, 5e-3, 5e-2)
_MACHINE = load_machine_model("machine_default")
TRAVEL_M = ([_MACHINE.axes[a].travel_min_m for a in AXES],
            [_MACHINE.axes[a].travel_max_m for a in AXES])


def _read(path: Path) -> str:
    return path.read_bytes().decode("utf-8")


def _check(path: Path, outcome: str, line: int, fragment: str) -> Program | None:
    """Parse and plan ``path`` as `millctl run` does; assert the expected outcome."""
    name = path.name
    try:
        program = parse_program(_read(path), name)
    except GcodeError as exc:
        assert outcome == "refused", str(exc)
        assert str(exc).startswith(f"{name}:{line}: ") and fragment in str(exc), str(exc)
        return None
    assert outcome in (RUNS, TRAVEL), f"{name} parsed, expected refused: {fragment}"
    # the planner takes it, then the machine's travel is checked on the planned path
    traj = plan_program(program, LIMITS, 1000.0, 0)
    assert math.isfinite(traj.duration) and traj.duration > 0.0
    if outcome == RUNS:
        traj.check_travel(*TRAVEL_M)
    else:
        with pytest.raises(ValueError) as exc:
            traj.check_travel(*TRAVEL_M)
        msg = str(exc.value)
        assert msg.startswith(f"{name}:{line}: motion leaves the travel limits: "), msg
        assert fragment in msg, msg
    return program


def test_the_table_covers_the_corpus_and_its_readme() -> None:
    files = sorted(p.name for p in CORPUS.glob("*.ngc"))
    assert files == sorted(EXPECTED)
    readme = (CORPUS / "README.md").read_text()
    assert all(f"`{f}`" in readme for f in files)
    sizes = [p.stat().st_size for p in CORPUS.glob("*.ngc")]
    assert max(sizes) < 20_000 and sum(sizes) < 300_000
    outcomes = [e[0] for e in EXPECTED.values()]
    assert outcomes.count(RUNS) >= 7 and outcomes.count("refused") >= 10


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_corpus_program_runs_or_is_refused_naming_its_feature(name: str) -> None:
    _check(CORPUS / name, *EXPECTED[name])


def _program(name: str) -> Program:
    return parse_program(_read(CORPUS / name), name)


def test_freecad_profile_figures() -> None:
    prog = _program("freecad_linuxcnc_profile.ngc")
    kinds = [m.kind for m in prog.moves]
    assert kinds == ["rapid"] * 3 + ["line"] + ["arc", "line"] * 4 + ["rapid"]
    first = prog.moves[4]
    assert first.line == 20
    assert first.center == pytest.approx([0.0, 0.0, -0.2 * MM])
    assert first.end == pytest.approx([-1.5 * MM, 0.0, -0.2 * MM])
    assert first.sweep_rad == pytest.approx(-math.pi / 2)  # G2: a clockwise quarter
    assert first.feed_m_s == pytest.approx(90 * MM / 60)
    assert all(m.spindle_rpm == 20000 for m in prog.moves)
    assert prog.moves[-1].end == pytest.approx([0.0, -1.5 * MM, 3 * MM])
    assert [n.split(":")[1] for n in prog.notes] == ["5"] * 4  # G54 G40 G49 G80, line 5


def test_cam_header_pocket_figures() -> None:
    prog = _program("cam_header_pocket.ngc")
    lines = [m for m in prog.moves if m.kind == "line"]
    assert len(lines) == 10 and len(prog.moves) == 14
    assert lines[5].end == pytest.approx([-1 * MM, -1 * MM, -0.2 * MM])  # the second pass
    assert lines[6].end == pytest.approx([1 * MM, -1 * MM, -0.2 * MM])
    assert prog.moves[-1].kind == "dwell" and prog.moves[-1].dwell_s == 2.0
    assert {n.split(":")[2].split()[0] for n in prog.notes} == {
        "G94", "G40", "G49", "G80", "G54", "M8", "M9"}


def test_fanuc_safe_start_figures() -> None:
    prog = _program("fanuc_safe_start.ngc")
    assert [m.kind for m in prog.moves] == ["rapid", "rapid", "line", "line", "arc", "line",
                                            "rapid"]
    assert prog.moves[0].end == pytest.approx([0.0, 0.0, 5 * MM])  # G00 beside G80
    arc = prog.moves[4]
    assert arc.center == pytest.approx([1 * MM, 1 * MM, -0.1 * MM])  # R3 from (4,1) to (1,4)
    assert arc.sweep_rad == pytest.approx(math.pi / 2)
    assert arc.spindle_rpm == 10000


def test_drill_expanded_figures() -> None:
    prog = _program("drill_expanded.ngc")
    bottoms = [m.end for m in prog.moves if m.kind == "line"]
    assert np.allclose(bottoms, [[1 * MM, 1 * MM, -1 * MM], [3 * MM, 1 * MM, -1 * MM],
                                 [3 * MM, 3 * MM, -1 * MM]])
    assert len(prog.moves) == 11


def test_helix_planes_figures() -> None:
    prog = _program("helix_planes.ngc")
    assert [m.kind for m in prog.moves] == ["rapid", "dwell", "line", "arc", "arc", "arc",
                                            "arc", "rapid"]
    assert prog.moves[1].dwell_s == 0.0  # m0: a stop, noted
    assert "helix_planes.ngc:6: M0 (program pause)" in prog.notes[0]
    helix = prog.moves[3]
    assert helix.sweep_rad == pytest.approx(4 * math.pi)  # p2: two turns
    assert helix.center == pytest.approx([1 * MM, 0.0, 1 * MM])
    assert helix.end == pytest.approx([2 * MM, 0.0, 0.0])
    zx = prog.moves[4]
    assert zx.normal == pytest.approx([0, 1, 0]) and zx.sweep_rad == pytest.approx(-math.pi)
    assert zx.center == pytest.approx([2 * MM, 0.0, -0.5 * MM])
    yz = prog.moves[5]
    assert yz.normal == pytest.approx([1, 0, 0]) and yz.end == pytest.approx(
        [2 * MM, 1 * MM, -1 * MM])
    absolute = prog.moves[6]  # g90.1: the centre (2, 2) as written, g61 in force
    assert absolute.center == pytest.approx([2 * MM, 2 * MM, -1 * MM])
    assert absolute.exact_stop and absolute.tolerance_m == pytest.approx(0.01 * MM)


def test_inch_and_grbl_and_windows_figures() -> None:
    inch = _program("inch_program.ngc")
    arc = inch.moves[4]
    assert arc.end == pytest.approx([0.3 * 25.4 * MM, 0.2 * 25.4 * MM, -0.004 * 25.4 * MM])
    # G2 R0.1 from (0.2, 0.1) to (0.3, 0.2): the centre right of the chord, (0.3, 0.1)
    assert arc.center == pytest.approx([0.3 * 25.4 * MM, 0.1 * 25.4 * MM, -0.004 * 25.4 * MM])
    assert arc.sweep_rad == pytest.approx(-math.pi / 2)
    assert inch.moves[3].feed_m_s == pytest.approx(3 * 25.4 * MM / 60)
    grbl = _program("grbl_style.ngc")
    assert grbl.moves[0].kind == "dwell" and grbl.moves[0].dwell_s == 1.0
    half = grbl.moves[4]
    assert half.center == pytest.approx([3 * MM, 1 * MM, -0.1 * MM])
    assert half.sweep_rad == pytest.approx(-math.pi)  # G2 (clockwise) about (3,1)
    raw = (CORPUS / "windows_crlf.ngc").read_bytes()
    assert raw.startswith(b"\xef\xbb\xbf") and raw.count(b"\r\n") == 7 and b"\x0c" in raw
    win = _program("windows_crlf.ngc")
    assert [(m.kind, m.line) for m in win.moves] == [("rapid", 3), ("line", 5), ("line", 6)]
    assert win.moves[-1].end == pytest.approx([2 * MM, 2 * MM, 0.0])


def _real_root() -> Path | None:
    root = os.environ.get("MILL_GCODE_CORPUS")
    return Path(root) if root else None


@pytest.mark.skipif(_real_root() is None, reason="MILL_GCODE_CORPUS names no local copy of "
                    "the public programs")
@pytest.mark.parametrize("key", sorted(REAL_PROGRAMS), ids=lambda k: k[2].rsplit("/", 1)[-1])
def test_public_program_runs_or_is_refused_naming_its_feature(key) -> None:
    repo, _commit, path = key
    root = _real_root()
    assert root is not None
    _check(root / repo / path, *REAL_PROGRAMS[key])
