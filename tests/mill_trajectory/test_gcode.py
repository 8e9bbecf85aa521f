"""The strict RS274/NGC subset (mill_trajectory.gcode): every supported word, every refusal."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mill_trajectory.gcode import GcodeError, GcodeOptions, parse_program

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
    ("G81 X1 Y1 Z-1 R1\n", 1, "canned cycle (G81) is not supported"),
    ("G43 H1\n", 1, "tool length offset (G43) is not supported"),
    ("G43\n", 1, "tool length offset (G43) is not supported"),
    ("T1 M6\n", 1, "unsupported word 'T1' (tool selection)"),
    ("M6\n", 1, "unsupported word 'M6' (tool change)"),
    ("M48\n", 1, "unsupported word 'M48'"),
    ("G1.04 X1 F1\n", 1, "unsupported word 'G1.04'"),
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


CAM_HEADER = "G90 G94 G17 G21 G40 G49 G80 G54\n"


def test_cam_header_restates_the_state_and_notes_each_word_once() -> None:
    prog = parse_program(CAM_HEADER + "G0 X1 Y2\nG40 G49 G80 G94 G54\nG1 X3 F60\nM2\n",
                         "cam.ngc")
    assert [m.kind for m in prog.moves] == ["rapid", "line"]
    assert prog.moves[0].end == pytest.approx([1 * MM, 2 * MM, 0])
    assert prog.moves[1].end == pytest.approx([3 * MM, 2 * MM, 0])
    assert prog.moves[1].feed_m_s == pytest.approx(1e-3)
    assert [n.split(":")[:3] for n in prog.notes] == [
        ["cam.ngc", "1", " G94 (feed in units per minute) is the reader's only feed mode"],
        ["cam.ngc", "1", " G40 (cutter compensation off) is the reader's only mode"],
        ["cam.ngc", "1", " G49 (no tool length offset) is the reader's only mode"],
        ["cam.ngc", "1", " G80 (cancel canned cycle)"],
        ["cam.ngc", "1", " G54 (work offset 1) is the only work offset"]]
    # the words of the subset read before (G17 G21 G90) give no note: the same program
    # without the new words gives the same moves and no notes
    plain = parse_program("G90 G17 G21\nG0 X1 Y2\nG1 X3 F60\nM2\n", "plain.ngc")
    assert plain.notes == ()
    assert [m.end.tolist() for m in plain.moves] == [m.end.tolist() for m in prog.moves]


def test_coolant_and_spindle_words_and_zero_padded_codes() -> None:
    prog = parse_program("G00 G17 G40 G49 G80 G90\nS12000 M03 M08\nG01 X1. F60.\n"
                         "M09\nM7\nM05\nM30\n", "fanuc.ngc")
    (line,) = prog.moves
    assert line.spindle_rpm == 12000 and line.end == pytest.approx([1 * MM, 0, 0])
    notes = "\n".join(prog.notes)
    assert "fanuc.ngc:2: M8 (flood coolant on)" in notes
    assert "fanuc.ngc:4: M9 (coolant off)" in notes and "fanuc.ngc:5: M7 (mist" in notes
    assert len(prog.notes) == 6  # G40 G49 G80 M8 M9 M7: each once


def test_g80_beside_a_motion_word_keeps_it_and_alone_ends_the_motion_mode() -> None:
    mv = parse_program("G0 G80 X1\nY1\n", "t.ngc").moves  # Fanuc's safe-start form
    assert [m.kind for m in mv] == ["rapid", "rapid"]
    assert mv[1].end == pytest.approx([1 * MM, 1 * MM, 0])
    with pytest.raises(GcodeError, match=r"^t.ngc:3: axis words without a motion mode"):
        parse_program("G1 X1 F10\nG80\nX2\n", "t.ngc")  # LinuxCNC: G80 ends G1


def test_m0_m1_are_stops_noted_once_or_refused_by_option() -> None:
    text = "F60\nG1 X1\nM0\nG1 X2 M1\nG1 X3\nM0\nM2\n"
    prog = parse_program(text, "p.ngc")
    assert [(m.kind, m.line) for m in prog.moves] == [
        ("line", 2), ("dwell", 3), ("line", 4), ("dwell", 4), ("line", 5), ("dwell", 6)]
    pause = prog.moves[3]
    assert pause.dwell_s == 0.0 and pause.exact_stop
    assert pause.start == pytest.approx([2 * MM, 0, 0])  # after the block's motion
    assert [n.split(":")[1] for n in prog.notes] == ["3", "4"]  # M0 once, M1 once
    with pytest.raises(GcodeError, match=r"^p.ngc:3: program pause \(M0\) refused"):
        parse_program(text, "p.ngc", options=GcodeOptions(refuse_pauses=True))


def test_m0_ends_nothing_and_m2_still_ends_the_program() -> None:
    mv = parse_program("F60\nM0\nG1 X1\nM2\nG1 X9\n", "t.ngc").moves
    assert [m.kind for m in mv] == ["dwell", "line"]


@pytest.mark.parametrize("text, fragment", [
    ("G41 D1 X2\n", "cutter radius compensation (G41) is not supported"),
    ("G42 X2\n", "cutter radius compensation (G42) is not supported"),
    ("G41.1 D2\n", "cutter radius compensation (G41.1) is not supported"),
    ("D1\n", "cutter radius compensation (D1) is not supported"),
    ("G43 H1 Z10\n", "tool length offset (G43) is not supported"),
    ("G43.1 Z1\n", "tool length offset (G43.1) is not supported"),
    ("G44 H2\n", "tool length offset (G44) is not supported"),
    ("H1\n", "tool length offset (H1) is not supported"),
    ("G73 X1 Z-1 R1 Q1\n", "canned cycle (G73) is not supported"),
    ("G76 P1 Z-1\n", "canned cycle (G76) is not supported"),
    ("G83 X1 Z-1 R1 Q1\n", "canned cycle (G83) is not supported"),
    ("G89 X1 Z-1 R1 P1\n", "canned cycle (G89) is not supported"),
    ("G98 G81 X1 Z-1 R1\n", "canned cycle return mode (G98) is not supported"),
    ("G55\n", "work offset (G55) is not supported: G54 is the only work offset"),
    ("G59\n", "work offset (G59) is not supported"),
    ("G59.3\n", "work offset (G59.3) is not supported"),
    ("G92 X0 Y0\n", "work offset (G92) is not supported"),
    ("G92.1\n", "work offset (G92.1) is not supported"),
    ("G10 L2 P1 X0\n", "offset setting (G10) is not supported"),
    ("G53 G0 Z0\n", "motion in machine coordinates (G53) is not supported"),
    ("G28 G91 Z0\n", "move to a stored position (G28) is not supported"),
    ("G93\n", "inverse time feed (G93) is not supported"),
    ("G95\n", "feed per revolution (G95) is not supported"),
    ("G38.2 Z-1 F1\n", "probing (G38.2) is not supported"),
    ("G5.2 X1 Y1 P1\n", "spline motion (G5.2) is not supported"),
    ("G1 X1 A5 F1\n", "unsupported word 'A5' (rotary axis)"),
    ("o<sub> sub\n", "unsupported word 'O<...' (O-word"),
    ("G7\n", "unsupported word 'G7'"),
])
def test_what_would_change_the_motion_is_refused_naming_the_feature(
        text: str, fragment: str) -> None:
    with pytest.raises(GcodeError) as exc:
        parse_program("G21\n" + text, "f.ngc")
    assert str(exc.value).startswith("f.ngc:2: "), str(exc.value)
    assert fragment in str(exc.value)


def test_dwell_above_60_s_is_refused_unless_allowed_and_p_is_seconds() -> None:
    (short,) = parse_program("G4 P60\n", "d.ngc").moves
    assert short.dwell_s == 60.0
    with pytest.raises(GcodeError) as exc:
        parse_program("G21\nG4 P500\n", "d.ngc")
    msg = str(exc.value)
    assert msg.startswith("d.ngc:2: G4 P500 is a dwell of 500 s (P is in seconds, as in "
                          "LinuxCNC; a Fanuc P is in milliseconds)")
    assert "--allow-long-dwell" in msg
    (long_,) = parse_program("G4 P500\n", "d.ngc",
                             options=GcodeOptions(allow_long_dwell=True)).moves
    assert long_.kind == "dwell" and long_.dwell_s == 500.0


DIGITS_400 = "9" * 400


@pytest.mark.parametrize("text, line", [
    (f"F10\nG2 X0 Y0 I1 P{DIGITS_400}\n", 2),  # arc turns (once an OverflowError)
    (f"G0 X{DIGITS_400}\n", 1),  # an axis word (once an error without a line)
    (f"G21\nG4 P{DIGITS_400}\n", 2),  # a dwell (once skipped silently)
    (f"G1 X1 F{DIGITS_400}.5\n", 1),
    (f"G{DIGITS_400}\n", 1),
    ("G0 X1000000001\n", 1),  # finite, above the range
])
def test_numbers_out_of_range_are_refused_at_their_line(text: str, line: int) -> None:
    with pytest.raises(GcodeError) as exc:
        parse_program(text, "n.ngc")
    msg = str(exc.value)
    assert msg.startswith(f"n.ngc:{line}: number out of range in '")
    assert "at most 1e+09 in magnitude" in msg and len(msg) < 160


def test_numbers_at_the_range_and_with_many_digits_are_read() -> None:
    (m,) = parse_program("G0 X1000000000\n", "n.ngc").moves
    assert m.end[0] == pytest.approx(1e6)
    (m,) = parse_program(f"G0 X0.{'0' * 398}1 Y{'0' * 300}2\n", "n.ngc").moves
    assert m.end == pytest.approx([0.0, 2 * MM, 0.0])


@pytest.mark.parametrize("text, fragment", [
    ("G0 X\u0661\n", "non-ASCII digit U+0661"),  # Arabic-Indic one: float() reads it
    ("G0 X1\u0662\n", "non-ASCII digit U+0662"),
    ("G0 X\uff11\n", "non-ASCII digit U+FF11"),  # fullwidth one
    ("G0 X1\u00a0Y1\n", "unexpected character U+00A0"),  # no-break space
    ("G0 \u00dfX1\n", "unexpected character U+00DF"),  # upper() would make it 'SS'
    ("G0 X1\rY1\n", "a carriage return inside a line"),  # no old-Mac line ends
    ("G0 X1\x0cY1\n", "unexpected character U+000C"),
    ("G0 X1\x1cY1\n", "unexpected character U+001C"),
    ("G0 X1\u2028Y1\n", "unexpected character U+2028"),
])
def test_only_ascii_words_outside_comments(text: str, fragment: str) -> None:
    with pytest.raises(GcodeError) as exc:
        parse_program("G21\n" + text, "a.ngc")
    assert str(exc.value).startswith("a.ngc:2: ") and fragment in str(exc.value)


@pytest.mark.parametrize("sep", ["\x0c", "\x0b", "\x1c", "\x1d", "\x1e", "\x85", "\u2028",
                                 "\u2029"])
def test_lines_are_counted_at_lf_only(sep: str) -> None:
    """A str.splitlines separator at a line end or inside a comment is no line break: the
    error of line 3 is reported at line 3."""
    text = f"G21 (page{sep}one)\nG0 X1\nG1 X2\n"
    with pytest.raises(GcodeError, match=r"^s.ngc:3: G1 before any F"):
        parse_program(text, "s.ngc")
    if sep in "\x0c\x0b":  # form and line feeds at a line end are blanks
        mv = parse_program(f"G0 X1{sep}\nF60 G1 X2{sep}\n", "s.ngc").moves
        assert [m.line for m in mv] == [1, 2]
    else:
        with pytest.raises(GcodeError, match=r"^s.ngc:1: unexpected character"):
            parse_program(f"G0 X1{sep}\nG1 X2\n", "s.ngc")


def test_crlf_line_ends_and_a_byte_order_mark() -> None:
    prog = parse_program("\ufeffG21 G90\r\n(c)\r\nG0 X1\r\n\r\nF60 G1 Y1\r\n", "w.ngc")
    assert [(m.kind, m.line) for m in prog.moves] == [("rapid", 3), ("line", 5)]
    assert prog.moves[1].end == pytest.approx([1 * MM, 1 * MM, 0])


def test_the_path_section_carries_the_reader_options() -> None:
    """`allow_long_dwell` and `refuse_pauses` of a `type: gcode` path, as the trajectory
    node's `path` parameter gives them (the scenario loader's route is tested in
    tests/mill_bringup/test_programs.py)."""
    from mill_common.config import parse_yaml
    from mill_trajectory.planning import PathLimits, plan_from_spec, spec_from_section

    limits = PathLimits(2e-3, 5e-3, 5e-2, 2e-3)
    lo, hi = [-math.inf] * 3, [math.inf] * 3

    def spec(program: str, keys: str = ""):
        return spec_from_section(parse_yaml(
            f'{{type: gcode, program: "{program}"{keys}}}', "path"))

    with pytest.raises(GcodeError, match=r"^program:2: G4 P61 is a dwell of 61 s"):
        plan_from_spec(spec("G21\\nG4 P61\\nG0 X0.1\\n"), limits, 1000.0, 0, lo, hi)
    allowed = spec("G21\\nG4 P61\\nG0 X0.1\\n", ", allow_long_dwell: true")
    assert allowed["allow_long_dwell"] is True
    traj = plan_from_spec(allowed, limits, 1000.0, 0, lo, hi)
    assert 61.0 < traj.duration < 62.0
    paused = spec("G21\\nM0\\nG0 X0.1\\n")
    assert "refuse_pauses" not in paused  # defaults stay out of the spec
    assert plan_from_spec(paused, limits, 1000.0, 0, lo, hi).duration > 0.0
    with pytest.raises(GcodeError, match=r"^program:2: program pause \(M0\) refused"):
        plan_from_spec(spec("G21\\nM0\\nG0 X0.1\\n", ", refuse_pauses: true"), limits, 1000.0,
                       0, lo, hi)
