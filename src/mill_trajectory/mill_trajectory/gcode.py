"""A strict reader of the RS274/NGC subset a LinuxCNC user or a CAM post-processor writes
for this machine.

Supported (as LinuxCNC reads them): G0 G1 G2 G3 (centre offsets I J K or R, full circles,
helices and P turns in the active plane), G4 P (dwell, seconds; above `MAX_DWELL_S` only with
`GcodeOptions.allow_long_dwell`), G17 G18 G19, G20 G21, G90 G91, G90.1 G91.1, G61, G64 [P],
F (units per minute), S, M3 M4 M5, M2 M30, N, `( )` and `;` comments, case-insensitive
words, spaces and tabs anywhere outside comments, `%` delimiter lines. Accepted as no-ops,
each noted once in `Program.notes` (they restate the reader's only state): G40, G49, G80,
G94, G54, M7 M8 M9; M0 and M1 stop the machine (a dwell of 0 s) and go on, or are refused
with `GcodeOptions.refuse_pauses`. What would change the motion is refused naming the
feature (cutter compensation G41/G42 and D, tool length offsets G43/G44 and H, canned cycles,
work offsets other than G54, ...: `gcode_words`); anything else (parameters `#`, expressions
`[ ]`, O-words, other G/M codes, other letters) as an unsupported word; each refusal is a
`GcodeError` naming the line. Numbers are ASCII digits with an optional sign and point, at
most `MAX_NUMBER` in magnitude; lines end at LF (or CR LF).

The result is a list of `Move`s in machine coordinates (metres): the program's coordinates
converted to metres plus the work origin. The machine starts at machine zero (where the
plant starts), so the first move starts there. Nothing here plans speeds.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np

from .gcode_words import G_GROUPS, M_GROUPS, NO_OP_NOTES, PAUSES, refusal, word_key

__all__ = ["GcodeError", "GcodeOptions", "Move", "Program", "parse_program",
           "ARC_TOLERANCE_ABS_M", "ARC_TOLERANCE_REL", "ARC_TOLERANCE_MAX_M", "MAX_DWELL_S",
           "MAX_NUMBER"]

MM = 1e-3
INCH = 25.4e-3
# LinuxCNC's arc end-point rule (rs274ngc, interp_arc.cc): the end point's distance to the
# centre may differ from the start's by at most 0.5 mm (0.05 in), and by more than
# 0.005 mm (0.0005 in) only if that is within 0.1 % of the radius. Metric values here.
ARC_TOLERANCE_MAX_M = 0.5e-3
ARC_TOLERANCE_ABS_M = 0.005e-3
ARC_TOLERANCE_REL = 1e-3
# Two points closer than this [m] are the same point (zero-length moves, full circles).
SAME_POINT_M = 1e-12
MAX_DWELL_S = 60.0  # a longer G4 P is refused unless allowed (a Fanuc P in ms reads as s)
MAX_NUMBER = 1e9  # a number of larger magnitude (or one that overflows) is refused

_NUMBER = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)")
_LINE_END_BLANKS = " \t\r\f\v"  # stripped at the end of a line (\r\n, form feeds)
# plane -> (first axis, second axis, normal axis) indices; offsets letters in the plane
_PLANES = {17: (0, 1, 2), 18: (2, 0, 1), 19: (1, 2, 0)}
_OFFSET_LETTERS = {17: ("I", "J"), 18: ("K", "I"), 19: ("J", "K")}
_AXIS_LETTERS = ("X", "Y", "Z")
_OFFSET_OF_AXIS = {"I": 0, "J": 1, "K": 2}


class GcodeError(ValueError):
    """A refused program: `str()` is `NAME:LINE: message`."""

    def __init__(self, name: str, line: int, message: str) -> None:
        super().__init__(f"{name}:{line}: {message}")
        self.line = line
        self.message = message


@dataclass(frozen=True)
class GcodeOptions:
    """What the reader allows beyond the default: a G4 P above `MAX_DWELL_S`
    (``allow_long_dwell``); M0/M1 refused instead of a stop (``refuse_pauses``)."""

    allow_long_dwell: bool = False
    refuse_pauses: bool = False


@dataclass(frozen=True)
class Move:
    """One motion of a program, machine coordinates in metres.

    kind: 'rapid' (G0), 'line' (G1), 'arc' (G2/G3, helix if the end leaves the plane),
    'dwell' (G4; M0/M1: 0 s). feed_m_s: the programmed feed [m/s] (rapid: NaN, the planner's
    rapid feed).
    Arcs: ``center`` in the plane of ``start``, ``normal`` the plane's unit normal,
    ``sweep_rad`` signed by the right-hand rule about ``normal`` (G3 > 0, G2 < 0).
    exact_stop: G61 in force (stop at the end of the move); tolerance_m: the G64 P tolerance
    (0: none given, blend as fast as the geometry allows). spindle_rpm: signed speed in force
    (M3 > 0, M4 < 0, M5 or no S: 0).
    """

    kind: str
    line: int
    start: np.ndarray
    end: np.ndarray
    feed_m_s: float
    exact_stop: bool
    tolerance_m: float
    spindle_rpm: float
    center: np.ndarray | None = None
    normal: np.ndarray | None = None
    sweep_rad: float = 0.0
    dwell_s: float = 0.0


@dataclass(frozen=True)
class Program:
    """A parsed program: its name (for messages), text, moves, and the notes of the words
    accepted as no-ops (`NAME:LINE: ...`, one per word, at its first line; for the log)."""

    name: str
    text: str
    moves: list[Move] = field(default_factory=list)
    notes: tuple[str, ...] = ()


def _strip_comments(raw: str, name: str, lineno: int) -> str:
    """The line without `( )` and `;` comments (no nesting, as in LinuxCNC)."""
    out = []
    i = 0
    while i < len(raw):
        ch = raw[i]
        if ch == ";":
            break
        if ch == "(":
            j = raw.find(")", i + 1)
            if j < 0:
                raise GcodeError(name, lineno, "unclosed comment '('")
            if "(" in raw[i + 1:j]:
                raise GcodeError(name, lineno, "nested comment '(' inside a comment")
            i = j + 1
            continue
        if ch == ")":
            raise GcodeError(name, lineno, "')' without '('")
        out.append(ch)
        i += 1
    return "".join(out)


def _bad_character(ch: str) -> str:
    """The message refusing a character outside comments that is not part of a word."""
    if ch == "\r":
        return ("unexpected character U+000D (a carriage return inside a line: lines end "
                "with \\n or \\r\\n)")
    if " " <= ch <= "~":
        return f"unexpected character '{ch}'"
    if ch.isdigit():
        return (f"non-ASCII digit U+{ord(ch):04X} '{ch}': numbers are written with the ASCII "
                "digits 0-9, a sign and a point")
    if ch.isprintable():
        return f"unexpected character U+{ord(ch):04X} '{ch}'"
    return f"unexpected character U+{ord(ch):04X} (a control or separator character)"


def _short(word: str) -> str:
    return word if len(word) <= 24 else f"{word[:20]}... ({len(word)} characters)"


def _words(code: str, name: str, lineno: int) -> list[tuple[str, float, str]]:
    """(letter, value, as written) of each word of a comment-free line; G and M values are
    their code numbers (`59.1`). Refuses what `gcode_words.refusal` refuses, as met."""
    for ch in code:
        if not (" " <= ch <= "~" or ch == "\t"):
            raise GcodeError(name, lineno, _bad_character(ch))
    text = code.replace(" ", "").replace("\t", "").upper()
    words = []
    i = 0
    while i < len(text):
        letter = text[i]
        if letter in "#[]":
            raise GcodeError(name, lineno, f"unsupported: parameters and expressions "
                                           f"('{letter}') are not part of the subset")
        if not "A" <= letter <= "Z":
            raise GcodeError(name, lineno, _bad_character(letter))
        m = _NUMBER.match(text, i + 1)
        if m is None:
            nxt = text[i + 1:i + 2]
            if nxt in ("#", "["):
                raise GcodeError(name, lineno, f"unsupported: '{letter}{nxt}...': parameters "
                                               "and expressions are not part of the subset")
            if letter == "O":  # a named O-word: o<name> sub
                raise GcodeError(name, lineno, f"unsupported word 'O{nxt}...' (O-word: "
                                               "subroutines and control flow)")
            raise GcodeError(name, lineno, f"word '{letter}' has no number")
        word = text[i:m.end()]
        value = float(m.group())
        if not math.isfinite(value) or abs(value) > MAX_NUMBER:
            raise GcodeError(name, lineno, f"number out of range in '{_short(word)}': at most "
                                           f"{MAX_NUMBER:g} in magnitude")
        if letter in "GM":
            code_number = round(value, 1)
            if abs(value * 10.0 - round(value * 10.0)) > 1e-6:  # G1.04 is not G1
                code_number = value
            value = code_number
        message = refusal(letter, value, word)
        if message is not None:
            raise GcodeError(name, lineno, message)
        words.append((letter, value, word))
        i = m.end()
    return words


@dataclass
class _State:
    """The interpreter's modal state (LinuxCNC's start-up defaults), the options and the
    notes so far (word -> note)."""

    position: np.ndarray
    options: GcodeOptions
    notes: dict[str, str]
    motion: float | None = None  # no motion mode until one is programmed
    plane: int = 17
    scale: float = MM  # G21
    absolute: bool = True  # G90
    arc_absolute: bool = False  # G91.1
    exact_stop: bool = False  # G64
    tolerance_m: float = 0.0
    feed_m_s: float | None = None
    spindle_speed: float = 0.0
    spindle_dir: int = 0


def parse_program(text: str, name: str = "program",
                  origin_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
                  options: GcodeOptions | None = None) -> Program:
    """Parse ``text``; ``origin_m``: machine coordinates [m] of the program's zero. Lines
    are counted at LF only (a CR before it, form feeds and blanks at a line's end are dropped;
    a byte-order mark at the start is skipped)."""
    if "\0" in text:
        raise GcodeError(name, 1, "not a text file (NUL bytes)")
    origin = np.asarray(origin_m, dtype=float)
    st = _State(position=-origin, options=options or GcodeOptions(), notes={})
    moves: list[Move] = []
    body = text[1:] if text.startswith("\ufeff") else text
    for lineno, raw in enumerate(body.split("\n"), start=1):
        code = _strip_comments(raw.rstrip(_LINE_END_BLANKS), name, lineno).strip(" \t")
        if not code or code == "%":
            continue
        if code.startswith("/"):
            raise GcodeError(name, lineno, "unsupported: block delete '/'")
        if _block(code, name, lineno, st, origin, moves):
            break  # M2 / M30: the rest of the file is not read (as in LinuxCNC)
    return Program(name, text, moves, tuple(st.notes.values()))


def _block(code: str, name: str, lineno: int, st: _State, origin: np.ndarray,
           moves: list[Move]) -> bool:
    """Execute one block; True at program end."""
    words = _words(code, name, lineno)
    vals: dict[str, float] = {}
    gcodes: dict[str, float] = {}
    mcodes: dict[str, float] = {}

    def err(msg: str) -> GcodeError:
        return GcodeError(name, lineno, msg)

    for letter, value, word in words:
        if letter in "GM":
            table, seen = (G_GROUPS, gcodes) if letter == "G" else (M_GROUPS, mcodes)
            group = table[value]
            if group in seen:
                what = "two motion words" if group == "motion" else f"two {group} words"
                raise err(f"{what} in one block ({letter}{_fmt(seen[group])} and {word})")
            seen[group] = value
            key = word_key(letter, value)
            if key in NO_OP_NOTES:
                st.notes.setdefault(key, f"{name}:{lineno}: {NO_OP_NOTES[key]}")
        else:
            if letter in vals:
                raise err(f"word '{letter}' twice in one block")
            vals[letter] = value
    if "motion" in gcodes and "non-modal" in gcodes:
        raise err("G4 and a motion word in one block")
    stop = mcodes.get("stopping")
    if stop in PAUSES and st.options.refuse_pauses:
        raise err(f"program pause (M{_fmt(stop)}) refused: pauses are refused for this run "
                  "(no operator resumes it)")
    vals.pop("N", None)

    # Order of execution as in LinuxCNC: feed, spindle speed, spindle, coolant (none),
    # dwell, plane, units, distance modes, path control, motion, stop.
    if "F" in vals:
        if vals["F"] <= 0:
            raise err(f"feed must be > 0, got F{_fmt(vals['F'])}")
    if "S" in vals:
        if vals["S"] < 0:
            raise err(f"spindle speed must be >= 0, got S{_fmt(vals['S'])}")
        st.spindle_speed = vals["S"]
    if "spindle" in mcodes:
        st.spindle_dir = {3.0: 1, 4.0: -1, 5.0: 0}[mcodes["spindle"]]
    spindle_rpm = st.spindle_dir * st.spindle_speed
    if "plane" in gcodes:
        st.plane = int(gcodes["plane"])
    if "units" in gcodes:
        st.scale = INCH if gcodes["units"] == 20.0 else MM
    if "F" in vals:
        st.feed_m_s = vals["F"] * st.scale / 60.0  # units per minute (G94)
    if "distance" in gcodes:
        st.absolute = gcodes["distance"] == 90.0
    if "arc distance" in gcodes:
        st.arc_absolute = gcodes["arc distance"] == 90.1
    p_used = False
    if "path control" in gcodes:
        st.exact_stop = gcodes["path control"] == 61.0
        if gcodes["path control"] == 64.0 and "P" in vals:
            if vals["P"] < 0:
                raise err(f"G64 P must be >= 0, got P{_fmt(vals['P'])}")
            st.tolerance_m = vals["P"] * st.scale
            p_used = True
        elif gcodes["path control"] == 64.0:
            st.tolerance_m = 0.0
    if "non-modal" in gcodes:  # G4
        _dwell(vals, st, err)
        moves.append(Move("dwell", lineno, st.position + origin, st.position + origin, math.nan,
                          True, st.tolerance_m, spindle_rpm, dwell_s=vals["P"]))
        p_used = True
    if "canned cycle" in gcodes and "motion" not in gcodes:
        st.motion = None  # G80 alone ends the motion mode (LinuxCNC)
    if "motion" in gcodes:
        st.motion = gcodes["motion"]
    axis_given = [a for a in _AXIS_LETTERS if a in vals]
    arc_words = [k for k in ("I", "J", "K", "R") if k in vals]
    if axis_given or ("motion" in gcodes and gcodes["motion"] in (2.0, 3.0)):
        if st.motion is None:
            raise err("axis words without a motion mode (G0, G1, G2 or G3)")
        p_used = _motion(vals, st, origin, moves, lineno, spindle_rpm, err) or p_used
    elif arc_words:
        raise err(f"{arc_words[0]} without an arc (G2/G3) and its end point")
    if "P" in vals and not p_used:
        raise err("P without G4, G64 or an arc")
    if stop in PAUSES:  # M0/M1: the machine stops at the end of the block, then goes on
        moves.append(Move("dwell", lineno, st.position + origin, st.position + origin, math.nan,
                          True, st.tolerance_m, spindle_rpm, dwell_s=0.0))
    return stop in (2.0, 30.0)


def _dwell(vals: dict[str, float], st: _State, err) -> None:
    """Check a G4 block's P (seconds, as in LinuxCNC)."""
    if "P" not in vals:
        raise err("G4 needs P (dwell in seconds)")
    p = vals["P"]
    if p < 0:
        raise err(f"dwell must be >= 0 s, got P{_fmt(p)}")
    if p > MAX_DWELL_S and not st.options.allow_long_dwell:
        raise err(f"G4 P{_fmt(p)} is a dwell of {_fmt(p)} s (P is in seconds, as in LinuxCNC; "
                  f"a Fanuc P is in milliseconds): above {MAX_DWELL_S:g} s it is refused "
                  "unless long dwells are allowed (millctl run --allow-long-dwell, or "
                  "`allow_long_dwell: true` in the scenario's path)")
    if any(k in vals for k in (*_AXIS_LETTERS, "I", "J", "K", "R")):
        raise err("G4 takes no axis, offset or R words")


def _fmt(v: float) -> str:
    return f"{v:g}"


def _motion(vals: dict[str, float], st: _State, origin: np.ndarray, moves: list[Move],
            lineno: int, spindle_rpm: float, err) -> bool:
    """Append the block's move; True if it used the P word (arc turns)."""
    target = st.position.copy()
    for i, a in enumerate(_AXIS_LETTERS):
        if a in vals:
            v = vals[a] * st.scale
            target[i] = v if st.absolute else st.position[i] + v
    g = st.motion
    assert g is not None  # the caller refuses axis words without a motion mode
    arc_words = [k for k in ("I", "J", "K", "R") if k in vals]
    if g in (0.0, 1.0):
        if arc_words:
            raise err(f"{arc_words[0]} with G{_fmt(g)} (offsets and R belong to G2/G3)")
        if g == 1.0 and st.feed_m_s is None:
            raise err("G1 before any F (feed)")
        if np.linalg.norm(target - st.position) > SAME_POINT_M:
            kind = "rapid" if g == 0.0 else "line"
            feed = math.nan if g == 0.0 else st.feed_m_s
            moves.append(Move(kind, lineno, st.position + origin, target + origin, feed,  # type: ignore[arg-type]
                              st.exact_stop, st.tolerance_m, spindle_rpm))
        st.position = target
        return False
    if st.feed_m_s is None:
        raise err(f"G{_fmt(g)} before any F (feed)")
    center, sweep, used_p = _arc_geometry(vals, st, target, g == 3.0, err)
    iu, iv, iw = _PLANES[st.plane]
    normal = np.zeros(3)
    normal[iw] = 1.0
    moves.append(Move("arc", lineno, st.position + origin, target + origin, st.feed_m_s,
                      st.exact_stop, st.tolerance_m, spindle_rpm, center=center + origin,
                      normal=normal, sweep_rad=sweep))
    st.position = target
    return used_p


def _arc_geometry(vals: dict[str, float], st: _State, target: np.ndarray, ccw: bool, err
                  ) -> tuple[np.ndarray, float, bool]:
    """Centre (program coordinates, in the start's plane) and signed sweep of an arc."""
    iu, iv, iw = _PLANES[st.plane]
    allowed = _OFFSET_LETTERS[st.plane]
    start = st.position
    for k in ("I", "J", "K"):
        if k in vals and k not in allowed:
            raise err(f"offset {k} is not in the active plane G{st.plane} (use "
                      f"{' and '.join(allowed)})")
    offsets = [k for k in allowed if k in vals]
    if not any(a in vals for a in _AXIS_LETTERS):
        raise err("arc without an end point (no axis word)")
    su, sv = start[iu], start[iv]
    eu, ev = target[iu], target[iv]
    chord = math.hypot(eu - su, ev - sv)
    turns = 1
    used_p = False
    if "P" in vals:
        if vals["P"] != int(vals["P"]) or vals["P"] < 1:
            raise err(f"arc P (turns) must be an integer >= 1, got P{_fmt(vals['P'])}")
        turns = int(vals["P"])
        used_p = True
    if "R" in vals:
        if offsets:
            raise err("arc with both R and centre offsets")
        r = vals["R"] * st.scale
        if chord <= SAME_POINT_M:
            raise err("R-form arc with its end point at its start point (zero length: use "
                      "centre offsets for a full circle)")
        if abs(r) < 0.5 * chord - ARC_TOLERANCE_ABS_M:
            raise err(f"arc radius {abs(r) / st.scale:g} is smaller than half the chord "
                      f"{0.5 * chord / st.scale:g}")
        half = 0.5 * chord
        h = math.sqrt(max(r * r - half * half, 0.0))
        mu, mv = 0.5 * (su + eu), 0.5 * (sv + ev)
        du, dv = (eu - su) / chord, (ev - sv) / chord
        # centre to the left of the chord for (CCW, R>0) and (CW, R<0)
        side = 1.0 if (ccw == (r > 0)) else -1.0
        cu, cv = mu - side * h * dv, mv + side * h * du
    else:
        if not offsets:
            raise err("arc with neither centre offsets (I J K) nor R")
        ou = vals.get(allowed[0], 0.0) * st.scale
        ov = vals.get(allowed[1], 0.0) * st.scale
        if st.arc_absolute:
            cu, cv = ou, ov
        else:
            cu, cv = su + ou, sv + ov
        r_start = math.hypot(su - cu, sv - cv)
        r_end = math.hypot(eu - cu, ev - cv)
        if r_start <= SAME_POINT_M:
            raise err("arc centre at its start point (zero radius)")
        diff = abs(r_end - r_start)
        if diff > ARC_TOLERANCE_MAX_M or (diff > ARC_TOLERANCE_ABS_M
                                           and diff > ARC_TOLERANCE_REL * r_start):
            raise err(f"arc end point is off its circle by {diff / st.scale:g} "
                      f"{'in' if st.scale == INCH else 'mm'} (radius at start "
                      f"{r_start / st.scale:g}, at end {r_end / st.scale:g}; allowed "
                      "0.005 mm, or 0.1 % of the radius up to 0.5 mm)")
        if chord > SAME_POINT_M:
            # the centre moved onto the chord's bisector: a circle through both end points
            mu, mv = 0.5 * (su + eu), 0.5 * (sv + ev)
            du, dv = (eu - su) / chord, (ev - sv) / chord
            along = (cu - mu) * (-dv) + (cv - mv) * du
            cu, cv = mu - along * dv, mv + along * du
    a0 = math.atan2(sv - cv, su - cu)
    a1 = math.atan2(ev - cv, eu - cu)
    sweep = a1 - a0
    if ccw:
        while sweep <= 0.0:
            sweep += 2 * math.pi
    else:
        while sweep >= 0.0:
            sweep -= 2 * math.pi
    if chord <= SAME_POINT_M:
        sweep = 2 * math.pi if ccw else -2 * math.pi  # full circle
    sweep += math.copysign(2 * math.pi * (turns - 1), sweep)
    if abs(sweep) * math.hypot(su - cu, sv - cv) <= SAME_POINT_M and \
            abs(target[iw] - start[iw]) <= SAME_POINT_M:
        raise err("zero-length arc")
    center = start.copy()
    center[iu], center[iv] = cu, cv
    return center, sweep, used_p
