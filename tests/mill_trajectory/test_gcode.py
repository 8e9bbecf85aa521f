"""The strict RS274/NGC subset (mill_trajectory.gcode): every supported word, every refusal."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mill_trajectory.gcode import GcodeError, parse_program

MM = 1e-3


def _moves(text: str, origin=(0.0, 0.0, 0.0)):
    return parse_program(text, "t.ngc", origin).moves


def test_lines_rapids_units_distance_modes_and_origin() -> None:
    mv = _moves("g21 g90\nG0 X1 Y2\nG91 G1 X1 F60\nG20 G1 Z0.1\nG90 G21 G0 X0 Y0 Z0\n",
                origin=(0.01, 0.0, -0.001))
    assert [m.kind for m in mv] == ["rapid", "line", "line", "rapid"]
    assert mv[0].start == pytest.approx([0.0, 0.0, 0.0])  # the machine starts at machine zero
    assert mv[0].end == pytest.approx([0.011, 0.002, 0.0])  # Z not programmed: unchanged
    assert mv[1].end == pytest.approx([0.012, 0.002, 0.0])
    assert mv[1].feed_m_s == pytest.approx(1e-3)  # F60 mm/min
    assert mv[2].end[2] == pytest.approx(2.54e-3)  # G20: inches, incremental
    assert mv[2].feed_m_s == pytest.approx(1e-3)  # G20 keeps the physical feed (as LinuxCNC)
    assert math.isnan(mv[3].feed_m_s)
    assert mv[3].end == pytest.approx([0.01, 0.0, -0.001])


def test_comments_case_spaces_n_words_and_percent() -> None:
    mv = _moves("%\n(header) ; more\nn10 g1 x 1.5 f 1 2 0 (feed) ; rest\nN20 G1 Y-.5\n%\n")
    assert mv[0].end == pytest.approx([1.5 * MM, 0, 0])
    assert mv[0].feed_m_s == pytest.approx(120 * MM / 60)
    assert mv[1].end == pytest.approx([1.5 * MM, -0.5 * MM, 0])
    assert mv[1].line == 4


@pytest.mark.parametrize("plane, words, center, normal", [
    (17, "G17 G3 X2 Y0 I1 J0", [1, 0, 0], [0, 0, 1]),
    (18, "G18 G3 X2 Z0 I1 K0", [1, 0, 0], [0, 1, 0]),
    (19, "G19 G3 Y2 Z0 J1 K0", [0, 1, 0], [1, 0, 0]),
])
def test_arcs_in_each_plane(plane: int, words: str, center, normal) -> None:
    (arc,) = _moves(f"F10\n{words}\n")
    assert arc.kind == "arc"
    assert arc.center == pytest.approx(np.array(center) * MM)
    assert arc.normal == pytest.approx(normal)
    assert arc.sweep_rad == pytest.approx(math.pi)  # G3: counter-clockwise half circle


def test_r_form_full_circle_turns_helix_and_absolute_centre() -> None:
    mv = _moves("F10\nG2 X2 Y0 R1\nG3 X0 Y0 R-1\nG2 X0 Y0 I1 J0\nG3 X0 Y0 Z1 I1 P2\n"
                "G90.1 G2 X2 Y0 I1 J0\nG91.1 G3 X0 Y0 I-1 J0\n")
    assert mv[0].sweep_rad == pytest.approx(-math.pi)
    assert mv[0].center == pytest.approx([1 * MM, 0, 0])
    assert mv[1].sweep_rad == pytest.approx(math.pi)  # R < 0 would be the long way; half: pi
    assert mv[2].sweep_rad == pytest.approx(-2 * math.pi)  # full circle
    assert mv[3].sweep_rad == pytest.approx(4 * math.pi)  # P2: two turns, a helix to Z1
    assert mv[3].end[2] == pytest.approx(1 * MM)
    assert mv[4].center == pytest.approx([1 * MM, 0, 1 * MM])  # G90.1: absolute centre
    assert mv[5].center == pytest.approx([1 * MM, 0, 1 * MM])


def test_r_form_long_way_for_negative_r() -> None:
    (short,) = _moves("F10\nG2 X1 Y1 R1\n")
    (long_,) = _moves("F10\nG2 X1 Y1 R-1\n")
    assert short.sweep_rad == pytest.approx(-math.pi / 2)
    assert long_.sweep_rad == pytest.approx(-3 * math.pi / 2)


def test_dwell_path_control_spindle_and_program_end() -> None:
    mv = _moves("S35000 M3 F4\nG61 G1 X1\nG4 P0.5\nG64 P0.002 G1 X2\nM4 G1 X3\nG64 G1 X4\n"
                "M5 G1 X5\nM30\nG1 X99\n")
    assert [m.kind for m in mv] == ["line", "dwell", "line", "line", "line", "line"]
    assert mv[0].exact_stop and mv[0].spindle_rpm == 35000
    assert mv[1].dwell_s == 0.5
    assert not mv[2].exact_stop and mv[2].tolerance_m == pytest.approx(2e-6)
    assert mv[3].spindle_rpm == -35000  # M4: counter-clockwise
    assert mv[4].tolerance_m == 0.0  # G64 without P: no tolerance
    assert mv[5].spindle_rpm == 0  # M5
    assert len(mv) == 6  # nothing after M30 is read


def test_modal_motion_continues_without_a_g_word() -> None:
    mv = _moves("G1 F10 X1\nY1\nG0 Z1\nX0\n")
    assert [m.kind for m in mv] == ["line", "line", "rapid", "rapid"]


REFUSALS = [
    ("G1 X1 F10\nG1 G0 X2\n", 2, "two motion words"),
    ("G17 G18\n", 1, "two plane words"),
    ("M3 M5\n", 1, "two spindle words"),
    ("G1 X1 X2 F1\n", 1, "word 'X' twice"),
    ("G1 X1\n", 1, "G1 before any F"),
    ("G2 X1 Y1 I1\n", 1, "G2 before any F"),
    ("F10\nG2 X2 Y0\n", 2, "neither centre offsets"),
    ("F10\nG2 X2 Y0 R1 I1\n", 2, "both R and centre offsets"),
    ("F10\nG2 X3 Y0 I1 J0\n", 2, "off its circle by 1"),
    ("F10\nG2 X2.01 Y0 I1 J0\n", 2, "off its circle by 0.01"),
    ("F10\nG2 X0 Y0 R1\n", 2, "zero length"),
    ("F10\nG2 X0 Y0 I0 J0\n", 2, "zero radius"),
    ("F10\nG2 X5 Y0 R1\n", 2, "smaller than half the chord"),
    ("F10\nG17 G2 X2 Y0 K1\n", 2, "offset K is not in the active plane"),
    ("F10\nG2 I1 J0\n", 2, "no axis word"),
    ("G1 X#1 F10\n", 1, "parameters and expressions"),
    ("#1 = 2\n", 1, "parameters and expressions"),
    ("G1 X[1+2] F10\n", 1, "parameters and expressions"),
    ("O100 sub\n", 1, "unsupported word 'O100'"),
    ("G81 X1 Y1 Z-1 R1\n", 1, "unsupported word 'G81'"),
    ("G43 H1\n", 1, "unsupported word 'H1'"),
    ("G43\n", 1, "unsupported word 'G43'"),
    ("T1 M6\n", 1, "unsupported word 'T1'"),
    ("M8\n", 1, "unsupported word 'M8'"),
    ("G1 A1 F1\n", 1, "unsupported word 'A1'"),
    ("X1\n", 1, "without a motion mode"),
    ("G1 X1 F0\n", 1, "feed must be > 0"),
    ("G4\n", 1, "G4 needs P"),
    ("G4 P1 X1\n", 1, "G4 takes no axis"),
    ("G1 F1 G4 P1\n", 1, "G4 and a motion word"),
    ("G1 X1 F1 P2\n", 1, "P without G4, G64 or an arc"),
    ("F1\nG2 X0 Y0 I1 P1.5\n", 2, "integer >= 1"),
    ("(open comment\n", 1, "unclosed comment"),
    ("G1 X1 F1 I1\n", 1, "offsets and R belong to G2/G3"),
    ("R1\n", 1, "R without an arc"),
    ("/G1 X1 F1\n", 1, "block delete"),
    ("G1 X1 F1 *\n", 1, "unexpected character '*'"),
    ("G1 X F1\n", 1, "word 'X' has no number"),
    ("G1 X1 F1\0\n", 1, "not a text file"),
]


@pytest.mark.parametrize("text, line, fragment", REFUSALS)
def test_refusals_name_line_and_word(text: str, line: int, fragment: str) -> None:
    with pytest.raises(GcodeError) as exc:
        parse_program(text, "bad.ngc")
    assert str(exc.value).startswith(f"bad.ngc:{line}: ")
    assert fragment in str(exc.value)
    assert "\n" not in str(exc.value)


def test_arc_end_tolerance_is_linuxcnc_rule() -> None:
    # 0.004 mm off a 1 mm radius: within 0.005 mm, accepted; the centre moves to the bisector
    (arc,) = _moves("F10\nG2 X2.004 Y0 I1 J0\n")
    assert np.linalg.norm(arc.end - arc.center) == pytest.approx(
        np.linalg.norm(arc.start - arc.center), rel=1e-12)
    # 0.9 mm off a 1000 mm radius: 0.09 % of the radius, but above the absolute 0.5 mm cap
    with pytest.raises(GcodeError, match="off its circle"):
        parse_program("F10\nG2 X2000.9 Y0 I1000 J0\n", "big.ngc")
    # 0.4 mm off a 1000 mm radius: 0.04 %, accepted
    parse_program("F10\nG2 X2000.4 Y0 I1000 J0\n", "big.ngc")
