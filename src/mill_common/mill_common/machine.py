"""The machine model file: per-axis transfer functions, command limits, encoders, travel.

Files give the transfer function's units (`input_unit: V`, `output_unit: um|mm|m`) and
scalars with unit suffixes; everything is converted to SI at load (m/V, V, m).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from mill_common.config import UNITS, ConfigError, Section, load_yaml
from mill_common.contract import AXES
from mill_common.lti import ModalSystem, modal_from_tf
from mill_common.resources import shipped_file, write_text_atomic

__all__ = ["AxisModel", "Friction", "MachineModel", "load_machine_model", "machine_model_path",
           "machine_model_text", "write_machine_model"]

DEFAULT_MODEL = "machine_default"


@dataclass(frozen=True)
class Friction:
    """Stick-slip friction referred to the amplifier input (V), off unless configured.

    A simple model of what the source saw on its machine: while the axis is stuck (|v| below
    `stuck_velocity_m_s`) a command of at most `static_v` produces no motion; otherwise a
    Coulomb term `coulomb_v` opposes the motion (or, breaking away, the command).
    """

    static_v: float
    coulomb_v: float
    stuck_velocity_m_s: float = 1e-6


@dataclass(frozen=True)
class AxisModel:
    """One axis: G(s) = num(s)/den(s) from command (V) to position (m)."""

    name: str
    num: tuple[float, ...]  # m/V, descending powers of s
    den: tuple[float, ...]
    command_limit_v: float
    encoder_resolution_m: float  # 0 disables quantisation
    travel_min_m: float
    travel_max_m: float
    friction: Friction | None = None

    def continuous(self) -> ModalSystem:
        """Continuous modal realisation (m/V)."""
        return modal_from_tf(self.num, self.den)

    def discrete(self, rate_hz: float) -> ModalSystem:
        """Exact zero-order-hold discretisation at the control rate."""
        return self.continuous().discretize(1.0 / rate_hz, "zoh")


@dataclass(frozen=True)
class MachineModel:
    description: str
    axes: dict[str, AxisModel]
    source: str  # file the model came from


def machine_model_path(name: str | None = None) -> Path:
    """A shipped model name (default `machine_default`) or a file path."""
    return shipped_file("mill_common", "config", name or DEFAULT_MODEL, "machine model")


def _axis(sec: Section, name: str) -> AxisModel:
    sec.string("input_unit", choices=("V",))
    out_unit = sec.string("output_unit", choices=("m", "mm", "um"))
    scale = UNITS["length"][out_unit]
    num = sec.numbers("num", min_length=1)
    den = sec.numbers("den", min_length=1)
    if den[0] == 0:
        raise ConfigError(f"{sec.where}.den: leading coefficient must be non-zero")
    if len(num) >= len(den):
        raise ConfigError(f"{sec.where}: the plant must be strictly proper (num shorter than "
                          "den): the measurement y_k is taken before u_k is applied")
    limit = sec.quantity("command_limit", "voltage", positive=True)
    res = sec.quantity("encoder_resolution", "length", default=0.0)
    if res < 0:
        raise ConfigError(f"{sec.where}.encoder_resolution: must be >= 0")
    lo = sec.quantity("travel_min", "length")
    hi = sec.quantity("travel_max", "length")
    if not lo < hi:
        raise ConfigError(f"{sec.where}: travel_min must be below travel_max")
    friction = _friction(sec.section("friction")) if sec.has("friction") else None
    sec.finish()
    return AxisModel(name, tuple(c * scale for c in num), tuple(den), limit, res, lo, hi,
                     friction)


def _friction(sec: Section) -> Friction | None:
    """`friction: {static_v, coulomb_v, stuck_velocity_um_s}`; `friction: null` = off."""
    if not sec.data:
        return None
    static = sec.quantity("static", "voltage")
    coulomb = sec.quantity("coulomb", "voltage")
    stuck = sec.quantity("stuck_velocity", "velocity", default=1e-6, positive=True)
    if not 0 <= coulomb <= static:
        raise ConfigError(f"{sec.where}: need 0 <= coulomb_v <= static_v")
    sec.finish()
    return Friction(static, coulomb, stuck)


def load_machine_model(path: str | Path | None = None) -> MachineModel:
    """Load and validate a machine model file (default: the shipped thesis machine)."""
    p = machine_model_path(str(path) if path is not None else None)
    top, _ = load_yaml(p, "machine model")
    desc = top.string("description", default="")
    axes_sec = top.section("axes")
    axes = {a: _axis(axes_sec.section(a), a) for a in AXES}
    axes_sec.finish()
    top.finish()
    return MachineModel(desc, axes, str(p))


def _fmt(values) -> str:
    return "[" + ", ".join(repr(float(v)) for v in values) + "]"


def machine_model_text(model: MachineModel, description: str,
                       comments: dict[str, list[str]] | None = None) -> str:
    """The model as a machine-model file (transfer functions in um/V, full precision)."""
    lines = ["# Machine model file (see mill_common.machine).", f"description: {description!r}",
             "axes:"]
    for a in AXES:
        ax = model.axes[a]
        lines += [f"  # {c}" for c in (comments or {}).get(a, [])]
        lines += [
            f"  {a}:",
            "    input_unit: V",
            "    output_unit: um",
            f"    num: {_fmt(c * 1e6 for c in ax.num)}",
            f"    den: {_fmt(ax.den)}",
            f"    command_limit_v: {ax.command_limit_v!r}",
            f"    encoder_resolution_nm: {ax.encoder_resolution_m * 1e9!r}",
            f"    travel_min_mm: {ax.travel_min_m * 1e3!r}",
            f"    travel_max_mm: {ax.travel_max_m * 1e3!r}",
        ]
        if ax.friction is not None:
            f = ax.friction
            lines.append(f"    friction: {{static_v: {f.static_v!r}, coulomb_v: {f.coulomb_v!r}, "
                         f"stuck_velocity_um_s: {f.stuck_velocity_m_s * 1e6!r}}}")
    return "\n".join(lines) + "\n"


def write_machine_model(model: MachineModel, path: str | Path, description: str,
                        comments: dict[str, list[str]] | None = None) -> Path:
    """Write atomically (temp file + rename); the result loads back with load_machine_model."""
    return write_text_atomic(path, machine_model_text(model, description, comments),
                             check=load_machine_model)
