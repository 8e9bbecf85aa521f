"""Controller specifications as scenarios state them, and the controllers they build.

A spec is plain data (validated at load); `build_*` turns it into the per-tick objects
that the offline simulator and the controller nodes both step.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from mill_common.config import ConfigError, Section
from mill_common.contract import AXES
from mill_control.contour import CrossCoupling
from mill_control.excited import Excited
from mill_control.hinf import LtiAxisController, load_controller_file, shipped_controller_path
from mill_control.pid import GAIN_UNITS, PidController, PidGains
from mill_plant.excitation import Multisine, design_multisine, verification_of
from mill_plant.model import MachineModel

__all__ = ["HinfSpec", "CcPidSpec", "ExcitationSpec", "ControllerSpec", "parse_controller",
           "build_axis_controller", "build_cross_coupling"]

# The source's cross-coupled PID table (parallel form P + I/s + D N s/(s+N)), gains read as
# V per mm of error: read as V per um they are not samplable at 1 kHz (see README).
THESIS_PID = {
    "x": (1.0, 0.01, 0.0005, 100.0),
    "y": (1.5, 0.01, 0.0005, 100.0),
    "z": (1.0, 0.01, 0.0005, 100.0),
}
THESIS_CC = (0.4, 0.005, 0.0005, 100.0)


@dataclass(frozen=True)
class HinfSpec:
    """An LTI controller per axis from a controller file (published or synthesised)."""

    file: str  # shipped name or path
    discretization: str = "tustin"
    reduce_above_rad_s: float | None = None
    anti_windup: bool = False
    kind: str = field(default="hinf", init=False)

    @property
    def cross_coupled(self) -> bool:
        return False


@dataclass(frozen=True)
class CcPidSpec:
    """Axis PIDs plus the cross-coupling PID on the contour error (gains in SI)."""

    axes: dict[str, PidGains]
    contour: PidGains
    anti_windup: bool = True
    gain_unit: str = "V/mm"  # as the file stated it (for reports)
    kind: str = field(default="ccpid", init=False)

    @property
    def cross_coupled(self) -> bool:
        return True


@dataclass(frozen=True)
class ExcitationSpec:
    """Identification experiment: a low-gain P law holds every axis; one axis also gets a
    multisine added to its command (closed-loop excitation: the near-integrating axes drift
    open loop)."""

    hold: dict[str, PidGains]  # the holding law per axis (SI: V/m, V s/m)
    axis: str  # the excited axis
    signal: Multisine
    kind: str = field(default="excitation", init=False)

    @property
    def cross_coupled(self) -> bool:
        return False


ControllerSpec = HinfSpec | CcPidSpec | ExcitationSpec

# The holding law of the shipped experiments (V/mm, V s/mm; N = 100 rad/s): a P law of
# 0.1 V/mm (X crossover about 5.7 rad/s, PM 92 deg; Z, a stable plant, stays below unit loop
# gain) and, for the lightly damped Y, a derivative term for damping (crossover 12.7 rad/s,
# PM 69 deg). Low gains leave the excitation, not the feedback, to move the axes.
HOLD_GAINS_V_PER_MM = {
    "x": (0.1, 0.0, 0.0, 100.0),
    "y": (0.1, 0.0, 0.02, 100.0),
    "z": (0.1, 0.0, 0.0, 100.0),
}


def _gains(sec: Section, unit: str, default: tuple[float, float, float, float]) -> PidGains:
    kp = sec.number("kp", default[0], min=0)
    ki = sec.number("ki", default[1], min=0)
    kd = sec.number("kd", default[2], min=0)
    n = sec.number("n", default[3], positive=True)
    sec.finish()
    return PidGains.from_unit(kp, ki, kd, n, unit)


def _parse_excitation(sec: Section, rate_hz: float, machine: MachineModel) -> ExcitationSpec:
    axis = sec.string("axis", choices=AXES)
    hold_sec = sec.section("hold", {})
    unit = hold_sec.string("gain_unit", "V/mm", choices=tuple(GAIN_UNITS))
    hold = {a: _gains(hold_sec.section(a, {}), unit, HOLD_GAINS_V_PER_MM[a]) for a in AXES}
    hold_sec.finish()
    kp = hold[axis].kp
    sig = sec.section("signal")
    kind = sig.string("kind", "identification", choices=("identification", "verification"))
    model = machine.axes[axis]
    lines = sig.integer("lines", min=1)
    working = sig.quantity("working_range", "length", default=2e-3, positive=True)
    amp = sig.optional_quantity("position_amplitude", "length", positive=True)
    try:
        ms = design_multisine(
            rate_hz, sig.quantity("f_min", "frequency_hz", positive=True),
            sig.quantity("f_max", "frequency_hz", positive=True), lines,
            period_s=sig.optional_quantity("period", "time", positive=True),
            repetitions=sig.integer("repetitions", 5, min=1),
            transient_periods=sig.integer("transient_periods", 1, min=0),
            position_amplitude_m=amp if amp is not None else working / lines,
            plant=model.continuous(), kp_v_per_m=kp, working_range_m=working,
            command_limit_v=model.command_limit_v)
        if kind == "verification":
            ms = verification_of(ms, sig.number("amplitude_scale", 0.7, positive=True))
    except ValueError as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(f"{sig.where}: {exc}") from None
    sig.finish()
    return ExcitationSpec(hold, axis, ms)


def parse_controller(sec: Section, rate_hz: float, machine: MachineModel) -> ControllerSpec:
    """The `controller:` section of a scenario (rate and machine: for experiment design)."""
    kind = sec.string("type", choices=("hinf", "ccpid", "excitation"))
    if kind == "excitation":
        spec: ControllerSpec = _parse_excitation(sec, rate_hz, machine)
    elif kind == "hinf":
        spec = HinfSpec(
            file=sec.string("file", "published_hinf"),
            discretization=sec.string("discretization", "tustin", choices=("tustin", "zoh")),
            reduce_above_rad_s=sec.optional_number("reduce_above_rad_s", positive=True),
            anti_windup=sec.boolean("anti_windup", False),
        )
        path = shipped_controller_path(spec.file)
        missing = [a for a in AXES if a not in load_controller_file(path)]
        if missing:
            raise ConfigError(f"{sec.where}.file: {path} has no controller for axis "
                              f"{', '.join(missing)}")
    else:
        unit = sec.string("gain_unit", "V/mm", choices=tuple(GAIN_UNITS))
        axes_sec = sec.section("axes", {})
        axes = {a: _gains(axes_sec.section(a, {}), unit, THESIS_PID[a]) for a in AXES}
        axes_sec.finish()
        spec = CcPidSpec(axes, _gains(sec.section("contour", {}), unit, THESIS_CC),
                         sec.boolean("anti_windup", True), unit)
    sec.finish()
    return spec


def build_axis_controller(spec: ControllerSpec, axis: str, rate_hz: float,
                          limit_v: float) -> LtiAxisController | PidController | Excited:
    """The per-tick controller of one axis: `step(error_m, feedforward_v) -> (u_v, sat)`."""
    if isinstance(spec, ExcitationSpec):
        law = PidController(spec.hold[axis], rate_hz, limit_v, anti_windup=False)
        return Excited(law, spec.signal.table()) if axis == spec.axis else law
    if isinstance(spec, HinfSpec):
        system = load_controller_file(shipped_controller_path(spec.file))[axis]
        return LtiAxisController(system, rate_hz, spec.discretization, spec.reduce_above_rad_s,
                                 limit_v, spec.anti_windup)
    return PidController(spec.axes[axis], rate_hz, limit_v, spec.anti_windup)


def build_cross_coupling(spec: ControllerSpec, rate_hz: float,
                         limit_v: float) -> CrossCoupling | None:
    """The CC controller of a cross-coupled spec, else None."""
    if isinstance(spec, CcPidSpec):
        return CrossCoupling(spec.contour, rate_hz, limit_v)
    return None
