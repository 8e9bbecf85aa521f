"""Path specifications as files give them: length keys with unit suffixes, converted to SI.

`{type: inclined_circle, diameter_mm: 5, start_mm: [0, 0, 0], ...}` becomes the SI dict that
`paths.path_from_spec` takes (`diameter: 0.005`, `start: [0, 0, 0]`).
"""

from __future__ import annotations

import math
import re
from typing import Any

from mill_common.config import UNITS, ConfigError, Section
from mill_trajectory.paths import path_from_spec

__all__ = ["path_spec_from_section"]

_LENGTH_KEY = re.compile(r"^(?P<base>.+)_(?P<unit>m|mm|um|nm)$")


def _si_value(v: Any, factor: float, where: str) -> Any:
    if isinstance(v, list):
        return [_si_value(x, factor, f"{where}[{i}]") for i, x in enumerate(v)]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ConfigError(f"{where}: expected a number, got {v!r}")
    if not math.isfinite(v):
        raise ConfigError(f"{where}: must be finite, got {v}")
    return float(v) * factor


def path_spec_from_section(sec: Section) -> dict[str, Any]:
    """Path keys with length units (`diameter_mm`, `start_mm`) converted to SI base keys."""
    spec: dict[str, Any] = {}
    for key, value in sec.data.items():
        m = _LENGTH_KEY.match(str(key))
        if m:
            spec[m["base"]] = _si_value(value, UNITS["length"][m["unit"]], sec.key_path(key))
        else:
            spec[key] = value
        sec.raw(key)
    try:
        path_from_spec(spec)
    except ValueError as exc:
        raise ConfigError(f"{sec.where}: {str(exc).removeprefix('path: ')}") from None
    return spec
