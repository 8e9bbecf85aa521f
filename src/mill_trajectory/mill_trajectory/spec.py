"""Path specifications as files give them: length keys with unit suffixes, converted to SI.

`{type: inclined_circle, diameter_mm: 5, start_mm: [0, 0, 0], ...}` becomes the SI dict that
`paths.path_from_spec` takes (`diameter: 0.005`, `start: [0, 0, 0]`).
"""

from __future__ import annotations

import difflib
import re
from typing import Any

from mill_common.config import UNITS, ConfigError, Section, check_number
from mill_trajectory.paths import _SPECS, path_from_spec

__all__ = ["path_spec_from_section"]

_LENGTH_KEY = re.compile(r"^(?P<base>.+)_(?P<unit>m|mm|um|nm)$")
# path keys that are lengths: a file gives them with a unit suffix, never bare
_LENGTHS = frozenset({"start", "end", "center", "diameter", "points", "side", "position"})
_WORDS = frozenset({"type", "axis", "plane"})  # path keys whose values are words


def _file_keys(kind: Any) -> list[str]:
    """The keys a file may give for a path type (lengths as `<name>_mm`), for messages."""
    required, optional, _ = _SPECS.get(kind, ((), {}, None))
    return sorted(f"{k}_mm" if k in _LENGTHS else k for k in {"type", *required, *optional})


def _check_keys(sec: Section) -> None:
    """The type is a string; bare length keys are refused with the suffixed spelling;
    unknown keys are listed against the names a file may use."""
    kind = sec.data.get("type")
    if "type" in sec.data and not isinstance(kind, str):
        raise ConfigError(f"{sec.key_path('type')}: expected a string (one of: "
                          f"{', '.join(sorted(_SPECS))}), got {type(kind).__name__} {kind!r}")
    names = _file_keys(kind) if kind in _SPECS else []
    for key in sec.data:
        key = str(key)
        m = _LENGTH_KEY.match(key)
        base = m["base"] if m else key
        if key in _LENGTHS:
            raise ConfigError(f"{sec.key_path(key)}: a length needs its unit in the key (did you "
                              f"mean '{key}_mm'? one of: "
                              f"{', '.join(f'{key}_{u}' for u in UNITS['length'])})")
        if names and (base if m else key) not in {n.removesuffix("_mm") for n in names}:
            hint = difflib.get_close_matches(key, names, n=1)
            raise ConfigError(f"{sec.key_path(key)}: unknown key"
                              + (f" (did you mean '{hint[0]}'?)" if hint else
                                 f" (expected one of: {', '.join(names)})"))


def _si_value(v: Any, factor: float, where: str) -> Any:
    if isinstance(v, list):
        return [_si_value(x, factor, f"{where}[{i}]") for i, x in enumerate(v)]
    return check_number(where, v, factor=factor)


def path_spec_from_section(sec: Section) -> dict[str, Any]:
    """Path keys with length units (`diameter_mm`, `start_mm`) converted to SI base keys."""
    _check_keys(sec)
    spec: dict[str, Any] = {}
    for key, value in sec.data.items():
        m = _LENGTH_KEY.match(str(key))
        if m:
            spec[m["base"]] = _si_value(value, UNITS["length"][m["unit"]], sec.key_path(key))
        elif key in _WORDS:
            spec[key] = value
        else:  # numbers without a unit (angles in degrees, a normal vector)
            spec[key] = _si_value(value, 1.0, sec.key_path(key))
        sec.raw(key)
    try:
        path_from_spec(spec)
    except ValueError as exc:
        raise ConfigError(f"{sec.where}: {str(exc).removeprefix('path: ')}") from None
    return spec
