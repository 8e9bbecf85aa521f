"""Strict YAML loading for scenario, machine-model and controller files.

Every file of the project is read through `load_yaml` and walked with `Section`, which:
- reads numbers the YAML 1.2 way (PyYAML's YAML 1.1 resolver reads `1e-8` as a string);
- checks types and ranges, and names the offending key in a one-line `ConfigError`;
- refuses unknown keys (with a did-you-mean hint), so a misspelt key never passes silently;
- converts quantities to SI at load: a quantity key carries its unit as a suffix
  (`diameter_mm: 5`, `feed_mm_min: 94`, `amplitude_um: 100`), exactly one spelling per key.
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

__all__ = ["ConfigError", "Section", "load_yaml", "UNITS"]


class ConfigError(ValueError):
    """A configuration file or value is invalid; the message is one line for the user."""


class _Loader(yaml.SafeLoader):
    """SafeLoader with the YAML 1.2 float syntax (`1e-8`, `5E3` are floats)."""


_FLOAT_RE = re.compile(
    r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |[-+]?\.[0-9_]+(?:[eE][-+]?[0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""",
    re.X,
)
_Loader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT_RE, list("-+0123456789."))


class _DuplicateKey(Exception):
    def __init__(self, key: Any, first: int, second: int) -> None:
        super().__init__(f"duplicate key {key!r} (lines {first} and {second})")


def _mapping_without_duplicates(loader: _Loader, node: yaml.MappingNode,
                                deep: bool = False) -> dict:
    """A YAML mapping; a key given twice is refused (PyYAML keeps the last silently)."""
    seen: dict[Any, int] = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=True)
        line = key_node.start_mark.line + 1
        if isinstance(key, (str, int, float, bool)) and key in seen:
            raise _DuplicateKey(key, seen[key], line)
        if isinstance(key, (str, int, float, bool)):
            seen[key] = line
    return loader.construct_mapping(node, deep=deep)


_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG,
                        _mapping_without_duplicates)

# unit suffix -> factor to SI, per quantity kind


# quantity kind -> {key suffix: factor to the kind's unit}. A kind's unit is the suffix with
# factor 1: SI (m, m/s, s, rad/s, rad, V, V/m, ...), except `frequency_hz`, which is read in
# Hz (signal design counts cycles); `angular_frequency` is the same quantity in rad/s.
UNITS: dict[str, dict[str, float]] = {
    "length": {"m": 1.0, "mm": 1e-3, "um": 1e-6, "nm": 1e-9},
    "velocity": {"m_s": 1.0, "mm_s": 1e-3, "mm_min": 1e-3 / 60.0, "um_s": 1e-6},
    "acceleration": {"m_s2": 1.0, "mm_s2": 1e-3},
    "jerk": {"m_s3": 1.0, "mm_s3": 1e-3},
    "time": {"s": 1.0, "ms": 1e-3},
    "angular_frequency": {"rad_s": 1.0, "hz": 2.0 * math.pi},
    "angle": {"rad": 1.0, "deg": math.pi / 180.0},
    "voltage": {"v": 1.0},
    "frequency_hz": {"hz": 1.0, "rad_s": 1.0 / (2.0 * math.pi)},
    "gain": {"v_per_m": 1.0, "v_per_mm": 1e3, "v_per_um": 1e6},
}

_MISSING = object()


def load_yaml(path: str | Path, what: str = "file") -> tuple[Section, str]:
    """Read a YAML file; return its top-level Section and its raw text."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read {what} {p}: {exc.strerror}") from None
    return parse_yaml(text, f"{p.name}"), text


def parse_yaml(text: str, where: str) -> Section:
    """Parse YAML text into a top-level Section (named `where` in messages)."""
    try:
        data = yaml.load(text, Loader=_Loader)  # a SafeLoader subclass: no arbitrary objects
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(f"{where}: invalid YAML{at}: {getattr(exc, 'problem', exc)}") from None
    except _DuplicateKey as exc:
        raise ConfigError(f"{where}: {exc}") from None
    return Section(data, where)


def _typename(v: Any) -> str:
    return "null" if v is None else type(v).__name__


class Section:
    """A mapping read key by key; `finish()` refuses the keys nobody asked for."""

    def __init__(self, data: Any, where: str) -> None:
        if not isinstance(data, Mapping):
            raise ConfigError(f"{where}: expected a mapping, got {_typename(data)}")
        self.data = dict(data)
        self.where = where
        self._used: set[str] = set()

    # -- plumbing -------------------------------------------------------------------
    def key_path(self, key: str) -> str:
        """Where `key` of this section is, for messages (`file.section.key`)."""
        return f"{self.where}.{key}"

    def has(self, key: str) -> bool:
        return key in self.data

    def _get(self, key: str, default: Any) -> Any:
        self._used.add(key)
        if key in self.data:
            return self.data[key]
        if default is _MISSING:
            self._raise_missing(key, [key])
        return default

    def _raise_missing(self, name: str, spellings: list[str]) -> None:
        """A required key is absent: point at a misspelt key if there is one."""
        unknown = [str(k) for k in self.data if k not in self._used]
        for spelling in spellings:
            hint = difflib.get_close_matches(spelling, unknown, n=1)
            if hint:
                raise ConfigError(f"{self.key_path(hint[0])}: unknown key (did you mean "
                                  f"'{spelling}'?)")
        options = f" ({', '.join(spellings)})" if len(spellings) > 1 else ""
        raise ConfigError(f"{self.key_path(name)}: required key is missing{options}")

    def finish(self) -> None:
        """Raise on keys that were never read."""
        unknown = sorted(set(self.data) - self._used)
        if unknown:
            key = unknown[0]
            hint = difflib.get_close_matches(str(key), sorted(self._used), n=1)
            extra = f" (did you mean '{hint[0]}'?)" if hint else (
                f" (expected one of: {', '.join(sorted(self._used))})" if self._used else "")
            raise ConfigError(f"{self.key_path(key)}: unknown key{extra}")

    # -- typed readers -------------------------------------------------------------
    def number(self, key: str, default: Any = _MISSING, *, min: float | None = None,
               max: float | None = None, positive: bool = False) -> float:
        """A finite float; `positive` requires > 0, min/max are inclusive bounds."""
        v = self._get(key, default)
        return self._check_number(self.key_path(key), v, min, max, positive)

    @staticmethod
    def _check_number(name: str, v: Any, lo: float | None, hi: float | None,
                      positive: bool) -> float:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ConfigError(f"{name}: expected a number, got {_typename(v)} {v!r}")
        v = float(v)
        if not math.isfinite(v):
            raise ConfigError(f"{name}: must be finite, got {v}")
        if positive and v <= 0:
            raise ConfigError(f"{name}: must be > 0, got {v:g}")
        if lo is not None and v < lo:
            raise ConfigError(f"{name}: must be >= {lo:g}, got {v:g}")
        if hi is not None and v > hi:
            raise ConfigError(f"{name}: must be <= {hi:g}, got {v:g}")
        return v

    def optional_number(self, key: str, **kw: Any) -> float | None:
        if self.data.get(key) is None:
            self._used.add(key)
            return None
        return self.number(key, **kw)

    def integer(self, key: str, default: Any = _MISSING, *, min: int | None = None) -> int:
        v = self._get(key, default)
        if isinstance(v, bool) or not isinstance(v, int):
            raise ConfigError(
                f"{self.key_path(key)}: expected an integer, got {_typename(v)} {v!r}")
        if min is not None and v < min:
            raise ConfigError(f"{self.key_path(key)}: must be >= {min}, got {v}")
        return v

    def boolean(self, key: str, default: Any = _MISSING) -> bool:
        v = self._get(key, default)
        if not isinstance(v, bool):
            raise ConfigError(f"{self.key_path(key)}: expected true or false, got {v!r}")
        return v

    def string(self, key: str, default: Any = _MISSING,
               choices: Iterable[str] | None = None) -> str:
        v = self._get(key, default)
        if not isinstance(v, str):
            raise ConfigError(f"{self.key_path(key)}: expected a string, got {_typename(v)} {v!r}")
        if choices is not None and v not in (ch := tuple(choices)):
            raise ConfigError(f"{self.key_path(key)}: {v!r} is not one of: {', '.join(ch)}")
        return v

    def numbers(self, key: str, default: Any = _MISSING, *, length: int | None = None,
                min_length: int = 0) -> list[float]:
        """A list of finite numbers."""
        v = self._get(key, default)
        name = self.key_path(key)
        if not isinstance(v, Sequence) or isinstance(v, str):
            raise ConfigError(f"{name}: expected a list of numbers, got {_typename(v)}")
        if length is not None and len(v) != length:
            raise ConfigError(f"{name}: expected {length} numbers, got {len(v)}")
        if len(v) < min_length:
            raise ConfigError(f"{name}: expected at least {min_length} numbers, got {len(v)}")
        return [self._check_number(f"{name}[{i}]", x, None, None, False) for i, x in enumerate(v)]

    def section(self, key: str, default: Any = _MISSING) -> Section:
        v = self._get(key, default)
        return Section({} if v is None else v, self.key_path(key))

    def sections(self, key: str, default: Any = _MISSING) -> list[Section]:
        """A list of mappings."""
        v = self._get(key, default)
        if v is None:
            return []
        if not isinstance(v, Sequence) or isinstance(v, str):
            raise ConfigError(f"{self.key_path(key)}: expected a list, got {_typename(v)}")
        return [Section(x, f"{self.key_path(key)}[{i}]") for i, x in enumerate(v)]

    def raw(self, key: str, default: Any = _MISSING) -> Any:
        return self._get(key, default)

    # -- quantities with units ------------------------------------------------------
    def _unit_key(self, base: str, kind: str) -> tuple[str, float] | None:
        units = UNITS[kind]
        found = [(f"{base}_{u}", f) for u, f in units.items() if f"{base}_{u}" in self.data]
        for k in (f"{base}_{u}" for u in units):
            self._used.add(k)
        if len(found) > 1:
            raise ConfigError(
                f"{self.where}: give {base} once, not as {' and '.join(k for k, _ in found)}")
        if base in self.data:
            self._used.add(base)
            raise ConfigError(
                f"{self.key_path(base)}: state the unit in the key, e.g. {base}_{next(iter(units))}"
                f" (one of: {', '.join(f'{base}_{u}' for u in units)})")
        return found[0] if found else None

    def _required_unit_key(self, base: str, kind: str, default: Any) -> tuple[str, float] | None:
        """The (key, factor) given for `base`; None when absent and a default exists."""
        hit = self._unit_key(base, kind)
        if hit is None and default is _MISSING:
            self._raise_missing(base, [f"{base}_{u}" for u in UNITS[kind]])
        return hit

    def quantity(self, base: str, kind: str, default: Any = _MISSING, **kw: Any) -> float:
        """A number given as `<base>_<unit>`, returned in SI units."""
        hit = self._required_unit_key(base, kind, default)
        if hit is None:
            return default
        key, factor = hit
        return self._check_number(self.key_path(key), self.data[key], None, None,
                                  kw.get("positive", False)) * factor

    def optional_quantity(self, base: str, kind: str, **kw: Any) -> float | None:
        hit = self._unit_key(base, kind)
        if hit is None or self.data[hit[0]] is None:
            return None
        return self.quantity(base, kind, **kw)

    def quantities(self, base: str, kind: str, default: Any = _MISSING, *,
                   length: int | None = None) -> list[float]:
        """A list of numbers given as `<base>_<unit>: [...]`, in SI units."""
        hit = self._required_unit_key(base, kind, default)
        if hit is None:
            return default
        key, factor = hit
        return [x * factor for x in self.numbers(key, length=length)]
