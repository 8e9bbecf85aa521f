"""Weight files for `millctl synth`: per-axis mixed-sensitivity weights.

Each axis gives either the source's parameters (`A`, `M`, `w0`, optional `w0_t`,
`max_control_v`) or explicit weights (`ws: {num, den}`, `w2: number`, `wt: {num, den}`),
and optionally its own `gamma_factor` (gamma = factor * gamma_opt).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from mill_common.config import ConfigError, Section, load_yaml
from mill_common.contract import AXES
from mill_common.resources import shipped_file
from mill_control.synthesis import Weights

__all__ = ["AxisWeights", "load_weights_file", "weights_path"]


@dataclass(frozen=True)
class AxisWeights:
    weights: Weights
    gamma_factor: float


def weights_path(name: str) -> Path:
    """A shipped weights name (e.g. `thesis_weights`) or a file path."""
    return shipped_file("mill_control", "config/weights", name, "weights")


def _tf(sec: Section) -> tuple[list[float], list[float]]:
    num = sec.numbers("num", min_length=1)
    den = sec.numbers("den", min_length=1)
    sec.finish()
    return num, den


def _axis(sec: Section, default_gamma: float) -> AxisWeights:
    gf = sec.number("gamma_factor", default_gamma, min=1.0)
    try:
        if sec.has("ws"):
            w = Weights.from_tf(_tf(sec.section("ws")), sec.number("w2", positive=True),
                                _tf(sec.section("wt")))
        else:
            w = Weights.from_params(sec.number("A", positive=True), sec.number("M", positive=True),
                                    sec.number("w0", positive=True),
                                    sec.quantity("max_control", "voltage", positive=True),
                                    sec.optional_number("w0_t", positive=True))
    except ValueError as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(f"{sec.where}: {exc}") from None
    sec.finish()
    return AxisWeights(w, gf)


def load_weights_file(name_or_path: str) -> dict[str, AxisWeights]:
    top, _ = load_yaml(weights_path(name_or_path), "weights file")
    top.string("description", "")
    gf = top.number("gamma_factor", 1.002, min=1.0)
    axes_sec = top.section("axes")
    out = {a: _axis(axes_sec.section(a), gf) for a in AXES if axes_sec.has(a)}
    axes_sec.finish()
    top.finish()
    if not out:
        raise ConfigError(f"{top.where}.axes: no axis given (x, y, z)")
    return out
