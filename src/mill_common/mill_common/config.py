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
import sys
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

from mill_common.paramschema import INT64_MAX, INT64_MIN

__all__ = ["ConfigError", "GuardedLoader", "MAX_ALIAS_NODES", "MAX_DEPTH", "Section", "UNITS",
           "YamlLimitError", "check_number", "load_yaml", "parse_yaml"]


class ConfigError(ValueError):
    """A configuration file or value is invalid; the message is one line for the user."""


MAX_DEPTH = 64  # nesting levels of a YAML document (mappings and lists)
MAX_ALIAS_NODES = 10_000  # nodes that aliases may repeat in one document, in all


class YamlLimitError(yaml.MarkedYAMLError):
    """A YAML document beyond a structural limit (nesting, aliases, numbers); `problem` says
    which, `problem_mark` where."""

    def __init__(self, problem: str, mark: Any) -> None:
        super().__init__(problem=problem, problem_mark=mark)


class GuardedLoader(yaml.SafeLoader):
    """SafeLoader (YAML 1.1 rules, as rcl reads params files) with limits that keep a
    hostile document small and fast: nesting at most MAX_DEPTH levels (deeper documents
    end in RecursionError), aliases repeating at most MAX_ALIAS_NODES nodes (a "billion
    laughs" document of a few hundred bytes expands to 10^9 nodes), no alias inside the
    node it names (a cyclic structure), and a value no constructor can make (an integer of
    more than 4300 digits, a 13th month) an error at its line."""

    def compose_document(self) -> Any:
        self._depth = 0
        self._repeated = 0
        self._open: list[str] = []
        self._extents: dict[int, tuple[int, int]] = {}
        return super().compose_document()

    def _extent(self, node: yaml.Node) -> tuple[int, int]:
        """(nodes, depth) of `node` with its aliases expanded (memoised per node)."""
        hit = self._extents.get(id(node))
        if hit is not None:
            return hit
        size, depth = 1, 1
        if isinstance(node, yaml.SequenceNode):
            children = node.value
        elif isinstance(node, yaml.MappingNode):
            children = [n for pair in node.value for n in pair]
        else:
            children = []
        for child in children:
            n, d = self._extent(child)
            size, depth = size + n, max(depth, d + 1)
        self._extents[id(node)] = (size, depth)
        return size, depth

    def compose_node(self, parent: Any, index: Any) -> Any:
        event = self.peek_event()
        if isinstance(event, yaml.AliasEvent):
            target = self.anchors.get(event.anchor)
            if event.anchor in self._open:
                raise YamlLimitError(f"alias *{event.anchor} inside the node it names "
                                     "(a cyclic structure)", event.start_mark)
            if target is not None:
                size, depth = self._extent(target)
                self._repeated += size
                if self._repeated > MAX_ALIAS_NODES:
                    raise YamlLimitError(f"aliases repeat more than {MAX_ALIAS_NODES} nodes "
                                         "(the limit of a document: write the values out)",
                                         event.start_mark)
                if self._depth + depth > MAX_DEPTH:
                    raise YamlLimitError(f"alias *{event.anchor} nests deeper than "
                                         f"{MAX_DEPTH} levels (the limit)", event.start_mark)
            return super().compose_node(parent, index)
        if self._depth >= MAX_DEPTH:
            raise YamlLimitError(f"nested deeper than {MAX_DEPTH} levels (the limit)",
                                 event.start_mark)
        anchor = getattr(event, "anchor", None)
        self._depth += 1
        if anchor is not None:
            self._open.append(anchor)
        try:
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1
            if anchor is not None:
                self._open.pop()

    def construct_object(self, node: yaml.Node, deep: bool = False) -> Any:
        try:
            return super().construct_object(node, deep=deep)
        except (ValueError, TypeError, OverflowError) as exc:
            if isinstance(exc, yaml.YAMLError):
                raise
            why = str(exc).split(";")[0]  # Python's int-digits message goes on with a hint
            raise YamlLimitError(f"cannot read the value {_short(node)}: {why}",
                                 node.start_mark) from None


def _short(node: yaml.Node) -> str:
    v = node.value if isinstance(node, yaml.ScalarNode) else f"<{node.tag}>"
    return repr(v if len(v) <= 40 else v[:37] + "...")


class _Loader(GuardedLoader):
    """The project's loader: GuardedLoader with the YAML 1.2 float syntax (`1e-8`, `5E3`
    are floats) and duplicate keys refused."""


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
    """Read a YAML file (through `userfile.read_user_text`: a regular UTF-8 file of at most
    `userfile.MAX_YAML_BYTES`); return its top-level Section and its raw text."""
    from mill_common.userfile import read_user_text

    p = Path(path)
    text = read_user_text(p, what)
    return parse_yaml(text, f"{p.name}"), text


def parse_yaml(text: str, where: str) -> Section:
    """Parse YAML text into a top-level Section (named `where` in messages)."""
    try:
        data = yaml.load(text, Loader=_Loader)  # a SafeLoader subclass: no arbitrary objects
    except YamlLimitError as exc:
        line = f":{exc.problem_mark.line + 1}" if exc.problem_mark is not None else ""
        raise ConfigError(f"{where}{line}: {exc.problem}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(f"{where}: invalid YAML{at}: {getattr(exc, 'problem', exc)}") from None
    except _DuplicateKey as exc:
        raise ConfigError(f"{where}: {exc}") from None
    return Section(data, where)


def _typename(v: Any) -> str:
    return "null" if v is None else type(v).__name__


def _clip(v: Any) -> str:
    """`repr(v)` shortened for a message (an integer may have 4300 digits)."""
    r = repr(v)
    return r if len(r) <= 40 else f"{r[:20]}...({len(r)} characters)"


_NORMAL = sys.float_info.min  # the smallest normal double, 2.2e-308


def check_number(name: str, v: Any, *, lo: float | None = None, hi: float | None = None,
                 positive: bool = False, factor: float = 1.0) -> float:
    """The one check of a number a file gives: `v` times `factor` (its unit to SI) as a
    float that is finite, and, unless it is 0, a normal double both as written and in SI
    (1e-320 or `feed_um_s: 1e-305` would underflow to 0 or lose precision in every formula
    downstream); `positive`: > 0; `lo`/`hi`: inclusive bounds on the SI value. One line
    naming `name` otherwise."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ConfigError(f"{name}: expected a number, got {_typename(v)} {_clip(v)}")
    try:
        x = float(v)
    except OverflowError:
        raise ConfigError(f"{name}: must be finite, got {_clip(v)} (beyond a double)") from None
    if not math.isfinite(x):
        raise ConfigError(f"{name}: must be finite, got {x}")
    si = x * factor
    if not math.isfinite(si):
        raise ConfigError(f"{name}: {x:g} is beyond a double in SI units")
    if x != 0.0 and (abs(x) < _NORMAL or abs(si) < _NORMAL):
        raise ConfigError(f"{name}: {x!r} is too small (below {_NORMAL:.3g}, the smallest "
                          f"normal double{', in SI units' if abs(x) >= _NORMAL else ''})")
    unit = "" if factor == 1.0 else " in SI units"
    if positive and si <= 0:
        raise ConfigError(f"{name}: must be > 0, got {x:g}")
    if lo is not None and si < lo:
        raise ConfigError(f"{name}: must be >= {lo:g}{unit}, got {x:g}")
    if hi is not None and si > hi:
        raise ConfigError(f"{name}: must be <= {hi:g}{unit}, got {x:g}")
    return si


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
        unknown = sorted(set(self.data) - self._used, key=str)  # keys of any type
        if unknown:
            key = unknown[0]
            hint = difflib.get_close_matches(str(key), sorted(self._used), n=1)
            extra = f" (did you mean '{hint[0]}'?)" if hint else (
                f" (expected one of: {', '.join(sorted(self._used))})" if self._used else "")
            raise ConfigError(f"{self.key_path(key)}: unknown key{extra}")

    # -- typed readers -------------------------------------------------------------
    def number(self, key: str, default: Any = _MISSING, *, min: float | None = None,
               max: float | None = None, positive: bool = False) -> float:
        """A finite float (see `check_number`); `positive` requires > 0, min/max are
        inclusive bounds."""
        v = self._get(key, default)
        return check_number(self.key_path(key), v, lo=min, hi=max, positive=positive)

    def optional_number(self, key: str, **kw: Any) -> float | None:
        if self.data.get(key) is None:
            self._used.add(key)
            return None
        return self.number(key, **kw)

    def integer(self, key: str, default: Any = _MISSING, *, min: int | None = None,
                max: int | None = None) -> int:
        """An integer within min..max (inclusive) and always within the 64-bit range that
        ROS parameters hold (`INT64_MIN..INT64_MAX`)."""
        v = self._get(key, default)
        name = self.key_path(key)
        if isinstance(v, bool) or not isinstance(v, int):
            raise ConfigError(f"{name}: expected an integer, got {_typename(v)} {_clip(v)}")
        if min is not None and v < min:
            raise ConfigError(f"{name}: must be >= {min}, got {_clip(v)}")
        if max is not None and v > max:
            raise ConfigError(f"{name}: must be <= {max}, got {_clip(v)}")
        if not INT64_MIN <= v <= INT64_MAX:
            raise ConfigError(f"{name}: must be within the 64-bit integer range "
                              f"({INT64_MIN}..{INT64_MAX}), got {_clip(v)}")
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
        return [check_number(f"{name}[{i}]", x) for i, x in enumerate(v)]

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
        """A number given as `<base>_<unit>`, returned in SI units (`positive`, and `min`,
        `max` on the SI value, as `check_number`)."""
        hit = self._required_unit_key(base, kind, default)
        if hit is None:
            return default
        key, factor = hit
        return check_number(self.key_path(key), self.data[key], lo=kw.get("min"),
                            hi=kw.get("max"), positive=kw.get("positive", False),
                            factor=factor)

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
        v = self._get(key, _MISSING)
        name = self.key_path(key)
        self.numbers(key, length=length)  # the list's shape and types
        return [check_number(f"{name}[{i}]", x, factor=factor) for i, x in enumerate(v)]
