"""The words of the G-code subset: the modal group of each accepted G and M code, the notes
of the words accepted as no-ops (they restate the reader's only state), and the refusal
message of each word that would change the motion (naming the feature, as LinuxCNC's manual
does) or that the reader does not know.
"""

from __future__ import annotations

__all__ = ["G_GROUPS", "M_GROUPS", "NO_OP_NOTES", "PAUSES", "LETTERS", "refusal", "word_key"]

# Letters whose words the reader interprets (the others are refused by `refusal`).
LETTERS = frozenset("GMNFSXYZIJKRP")

G_GROUPS = {  # modal group of each accepted G code (LinuxCNC's numbering)
    0.0: "motion", 1.0: "motion", 2.0: "motion", 3.0: "motion", 4.0: "non-modal",
    17.0: "plane", 18.0: "plane", 19.0: "plane", 20.0: "units", 21.0: "units",
    90.0: "distance", 91.0: "distance", 90.1: "arc distance", 91.1: "arc distance",
    61.0: "path control", 64.0: "path control",
    40.0: "cutter compensation", 49.0: "tool length offset", 94.0: "feed mode",
    54.0: "work offset",
    # LinuxCNC puts G80 in the motion group; Fanuc's safe-start lines write it beside G0
    # (`G0 G17 G40 G49 G80 G90`). Either way no cycle runs: alone, G80 ends the motion mode
    # (LinuxCNC's reading), so axis words after it need a motion word again.
    80.0: "canned cycle",
}
M_GROUPS = {0.0: "stopping", 1.0: "stopping", 2.0: "stopping", 30.0: "stopping",
            3.0: "spindle", 4.0: "spindle", 5.0: "spindle",
            7.0: "coolant", 8.0: "coolant", 9.0: "coolant"}
PAUSES = (0.0, 1.0)  # M0 (program pause), M1 (optional pause)

# Words accepted as no-ops: the note each gives (once per program).
NO_OP_NOTES = {
    "G40": "G40 (cutter compensation off) is the reader's only mode: the tool centre follows "
           "the programmed path",
    "G49": "G49 (no tool length offset) is the reader's only mode",
    "G80": "G80 (cancel canned cycle): no cycle is active (the reader runs none)",
    "G94": "G94 (feed in units per minute) is the reader's only feed mode",
    "G54": "G54 (work offset 1) is the only work offset: the program's zero is the "
           "scenario's origin_mm",
    "M0": "M0 (program pause): the machine stops here and goes on at once (no operator)",
    "M1": "M1 (optional pause): the machine stops here and goes on at once (no operator)",
    "M7": "M7 (mist coolant on): the machine has no coolant: ignored",
    "M8": "M8 (flood coolant on): the machine has no coolant: ignored",
    "M9": "M9 (coolant off): the machine has no coolant: ignored",
}

_NOT_SUPPORTED = "is not supported"
_G_FEATURES: dict[float, tuple[str, str]] = {}  # number -> (feature, why it is refused)


def _features(numbers: tuple[float, ...], feature: str, why: str) -> None:
    for n in numbers:
        _G_FEATURES[n] = (feature, why)


_features((41.0, 42.0, 41.1, 42.1), "cutter radius compensation",
          "the reader moves the tool centre along the programmed path (G40): program the "
          "tool centre path")
_features((43.0, 43.1, 43.2, 44.0), "tool length offset",
          "the reader applies none (G49): program the tool tip in the work coordinates")
_features((73.0, 74.0, 76.0, 81.0, 82.0, 83.0, 84.0, 85.0, 86.0, 87.0, 88.0, 89.0),
          "canned cycle", "write the cycle out as G0/G1 moves (the CAM's 'expand cycles')")
_features((98.0, 99.0), "canned cycle return mode", "the reader runs no canned cycles")
_features((55.0, 56.0, 57.0, 58.0, 59.0, 59.1, 59.2, 59.3, 92.0, 92.1, 92.2, 92.3, 52.0),
          "work offset", "G54 is the only work offset (its zero is the scenario's origin_mm)")
_features((10.0,), "offset setting", "the reader keeps no offset or tool tables")
_features((53.0,), "motion in machine coordinates",
          "the reader moves in the program's coordinates (G54)")
_features((28.0, 28.1, 30.0, 30.1), "move to a stored position",
          "program the position with G0")
_features((93.0,), "inverse time feed", "the reader's feed is in units per minute (G94)")
_features((95.0,), "feed per revolution", "the reader's feed is in units per minute (G94)")
_features((96.0, 97.0), "spindle speed mode", "S is in rpm without G96/G97")
_features((33.0, 33.1), "spindle-synchronised motion", "the reader has no spindle "
          "encoder")
_features((38.2, 38.3, 38.4, 38.5), "probing", "the reader runs no probe")
_features((5.0, 5.1, 5.2, 5.3), "spline motion", "the CAM can write the path as lines and "
          "arcs")

_LETTER_FEATURES = {
    "D": ("cutter radius compensation", "the reader moves the tool centre along the "
          "programmed path (G40): program the tool centre path"),
    "H": ("tool length offset", "the reader applies none (G49): program the tool tip in the "
          "work coordinates"),
}
_LETTER_NAMES = {"T": "tool selection", "O": "O-word: subroutines and control flow",
                 "A": "rotary axis", "B": "rotary axis", "C": "rotary axis",
                 "U": "extra axis", "V": "extra axis", "W": "extra axis",
                 "Q": "canned cycle or spline parameter", "L": "G10 or cycle repeat parameter"}
_M_NAMES = {6.0: "tool change", 60.0: "pallet change", 19.0: "spindle orientation"}


def word_key(letter: str, number: float) -> str:
    """The word's canonical spelling (`G94`, `M8`, `G59.1`)."""
    return f"{letter}{number:g}"


def refusal(letter: str, number: float, word: str) -> str | None:
    """The message refusing a word (None if the reader accepts it). G and M numbers are
    rounded to one decimal as written (`G59.1`)."""
    if letter == "G":
        if number in G_GROUPS:
            return None
        if number in _G_FEATURES:
            feature, why = _G_FEATURES[number]
            return f"{feature} ({word}) {_NOT_SUPPORTED}: {why}"
        return f"unsupported word '{word}'"
    if letter == "M":
        if number in M_GROUPS:
            return None
        name = _M_NAMES.get(number)
        return f"unsupported word '{word}'" + (f" ({name})" if name else "")
    if letter in LETTERS:
        return None
    if letter in _LETTER_FEATURES:
        feature, why = _LETTER_FEATURES[letter]
        return f"{feature} ({word}) {_NOT_SUPPORTED}: {why}"
    name = _LETTER_NAMES.get(letter)
    return f"unsupported word '{word}'" + (f" ({name})" if name else "")
