"""Controller specifications as scenarios state them, and the controllers they build.

A spec is plain data (validated at load); `build_*` turns it into the per-tick objects
that the offline simulator and the controller nodes both step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from mill_common.config import ConfigError, Section, check_number, parse_yaml
from mill_common.contract import AXES
from mill_common.excitation import Multisine, design_multisine, verification_of
from mill_common.machine import MachineModel, load_machine_model
from mill_common.paramschema import INT64_MAX
from mill_control.axis_law import AxisLaw
from mill_control.contour import CrossCoupling
from mill_control.excited import Excited
from mill_control.feedforward import ModelInverseFeedforward, feedforward_model
from mill_control.hinf import LtiAxisController, load_controller_file, shipped_controller_path
from mill_control.internal_model import (
    HARMONIC_ANTI_WINDUP,
    AdaptivePlugInController,
    ContourModelSpec,
    InternalModelSpec,
    PlugInController,
    ReferenceCrossCoupling,
    design_bank,
)
from mill_control.pid import GAIN_UNITS, PidController, PidGains

__all__ = ["HinfSpec", "PidSpec", "CcPidSpec", "ExcitationSpec", "ControllerSpec",
           "parse_controller", "parse_controller_text", "build_axis_controller",
           "build_axis_law", "build_cross_coupling", "FEEDFORWARD_TYPES"]

# `feedforward: {type: ...}` of any controller: the inverse of the axis model
FEEDFORWARD_TYPES = ("model_inverse",)

# The source's cross-coupled PID table (parallel form P + I/s + D N s/(s+N)), gains read as
# V per mm of error: read as V per um they are not samplable at 1 kHz (see docs/user-guide.md).
THESIS_PID = {
    "x": (1.0, 0.01, 0.0005, 100.0),
    "y": (1.5, 0.01, 0.0005, 100.0),
    "z": (1.0, 0.01, 0.0005, 100.0),
}
THESIS_CC = (0.4, 0.005, 0.0005, 100.0)


@dataclass(frozen=True)
class HinfSpec:
    """An LTI controller per axis from a controller file (published or synthesised),
    optionally with a model-inverse feedforward, internal models of a periodic disturbance
    (plug-in, `internal_model`) and cross-coupling (`contour`: a PID on the contour error
    whose volts are added to the commands, or a ContourModelSpec: a reference shift)."""

    file: str  # shipped name or path
    discretization: str = "tustin"
    reduce_above_rad_s: float | None = None
    anti_windup: bool = False
    feedforward: str | None = None  # one of FEEDFORWARD_TYPES
    internal_model: InternalModelSpec | None = None
    contour: PidGains | ContourModelSpec | None = None
    kind: str = field(default="hinf", init=False)

    @property
    def cross_coupled(self) -> bool:
        return self.contour is not None


@dataclass(frozen=True)
class PidSpec:
    """Axis PIDs (gains in SI) and, when `contour` is given, the cross-coupling PID on the
    contour error (the source's CC-PID); without it, plain per-axis PIDs."""

    axes: dict[str, PidGains]
    contour: PidGains | None
    anti_windup: bool = True
    gain_unit: str = "V/mm"  # as the file stated it (for reports)
    feedforward: str | None = None

    @property
    def kind(self) -> str:
        return "ccpid" if self.contour is not None else "pid"

    @property
    def cross_coupled(self) -> bool:
        return self.contour is not None


CcPidSpec = PidSpec  # the earlier name (it also described plain PIDs)


@dataclass(frozen=True)
class ExcitationSpec:
    """Identification experiment: a low-gain law holds every axis; one axis (or several at
    once, each on its own lines) also gets a multisine added to its command (closed-loop
    excitation: the near-integrating axes drift open loop)."""

    hold: dict[str, PidGains]  # the holding law per axis (SI: V/m, V s/m)
    axis: str  # the excited axis (the first one when several are excited)
    signal: Multisine
    also: tuple[tuple[str, Multisine], ...] = ()  # further axes excited at the same time
    kind: str = field(default="excitation", init=False)

    @property
    def cross_coupled(self) -> bool:
        return False

    @property
    def signals(self) -> dict[str, Multisine]:
        """Every excited axis and its multisine."""
        return {self.axis: self.signal, **dict(self.also)}

    @property
    def n_ticks(self) -> int:
        """Ticks of the whole experiment (the longest signal's)."""
        return max(ms.n_ticks for ms in self.signals.values())


ControllerSpec = HinfSpec | PidSpec | ExcitationSpec

# The holding law of the shipped experiments (V/mm, V s/mm; N = 100 rad/s): a P law of
# 0.1 V/mm (X crossover about 5.7 rad/s, PM 92 deg; Z, a stable plant, stays below unit loop
# gain) and, for the lightly damped Y, a derivative term for damping (crossover 12.7 rad/s,
# PM 69 deg). Low gains leave the excitation, not the feedback, to move the axes.
HOLD_GAINS_V_PER_MM = {
    "x": (0.1, 0.0, 0.0, 100.0),
    "y": (0.1, 0.0, 0.02, 100.0),
    "z": (0.1, 0.0, 0.0, 100.0),
}


MAX_FILTER_RAD_S = 1e9  # a PID's derivative filter n: far above any control rate's Nyquist


def _gains(sec: Section, unit: str,
           default: tuple[float, float, float, float] | None = None) -> PidGains:
    """kp, ki, kd [V per `unit`...] and n of a section (required without `default`)."""
    def number(i: int, key: str, **kw: Any) -> float:
        return sec.number(key, **kw) if default is None else sec.number(key, default[i], **kw)

    kp, ki, kd = (number(i, k, min=0) for i, k in enumerate(("kp", "ki", "kd")))
    n = number(3, "n", positive=True, max=MAX_FILTER_RAD_S)
    sec.finish()
    for key, v in (("kp", kp), ("ki", ki), ("kd", kd)):  # finite and normal in V/m too
        check_number(sec.key_path(key), v, factor=GAIN_UNITS[unit])
    if not math.isfinite(kd * GAIN_UNITS[unit] * n):  # the derivative term's gain, kd n
        raise ConfigError(f"{sec.where}: kd x n = {kd:g} x {n:g} is beyond a double in V/m/s")
    return PidGains.from_unit(kp, ki, kd, n, unit)


def _lines(sec: Section, rate_hz: float) -> tuple[tuple[str, Multisine], ...]:
    """`signals:`: explicit multisines per axis (period, repetitions and transient periods
    shared; per axis `harmonics`, `amplitudes_v`, `phases_rad`), as designed from data."""
    period = sec.integer("period_ticks", min=2)
    reps = sec.integer("repetitions", 1, min=1)
    transient = sec.integer("transient_periods", 0, min=0)
    fade = sec.integer("fade_in_ticks", 0, min=0)
    out = []
    for a in AXES:
        if not sec.has(a):
            continue
        ax = sec.section(a)
        harmonics = ax.raw("harmonics")
        if not isinstance(harmonics, list) or not all(
                isinstance(h, int) and not isinstance(h, bool) for h in harmonics):
            raise ConfigError(f"{ax.where}.harmonics: expected a list of integers")
        n = len(harmonics)
        try:
            ms = Multisine(rate_hz, period, tuple(harmonics),
                           tuple(ax.numbers("amplitudes_v", length=n)),
                           tuple(ax.numbers("phases_rad", length=n)), reps, transient, fade)
        except ValueError as exc:
            raise ConfigError(f"{ax.where}: {exc}") from None
        ax.finish()
        out.append((a, ms))
    sec.finish()
    if not out:
        raise ConfigError(f"{sec.where}: no axis given (x, y, z)")
    used = [h for _, ms in out for h in ms.harmonics]
    if len(set(used)) != len(used):
        raise ConfigError(f"{sec.where}: the axes must be excited on disjoint harmonics")
    return tuple(out)


def _parse_excitation(sec: Section, rate_hz: float, machine: MachineModel) -> ExcitationSpec:
    hold_sec = sec.section("hold", {})
    unit = hold_sec.string("gain_unit", "V/mm", choices=tuple(GAIN_UNITS))
    hold = {a: _gains(hold_sec.section(a, {}), unit, HOLD_GAINS_V_PER_MM[a]) for a in AXES}
    hold_sec.finish()
    if sec.has("signals"):
        if sec.has("axis") or sec.has("signal"):
            raise ConfigError(f"{sec.where}: give either signals or axis and signal")
        signals = _lines(sec.section("signals"), rate_hz)
        sec.finish()
        return ExcitationSpec(hold, signals[0][0], signals[0][1], signals[1:])
    axis = sec.string("axis", choices=AXES)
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


def parse_controller_text(text: str, model: str | None, rate_hz: float
                          ) -> tuple[MachineModel, ControllerSpec]:
    """(machine, spec) of a scenario's `controller:` section given as YAML text and a machine
    model file (None: the default): what the controller nodes receive."""
    machine = load_machine_model(model)
    return machine, parse_controller(parse_yaml(text, "controller"), rate_hz, machine)


def _feedforward(sec: Section) -> str | None:
    if not sec.has("feedforward") or sec.data["feedforward"] is None:
        sec.raw("feedforward", None)
        return None
    ff = sec.section("feedforward")
    kind = ff.string("type", choices=FEEDFORWARD_TYPES)
    ff.finish()
    return kind


def _harmonic_list(sec: Section, key: str, default: list[int],
                   name: str | None = None) -> tuple[int, ...]:
    raw = sec.raw(key, default)
    name = name or f"{sec.where}.{key}"
    if not isinstance(raw, list) or not all(isinstance(h, int) and not isinstance(h, bool)
                                            and 0 <= h <= INT64_MAX for h in raw):
        raise ConfigError(f"{name}: expected a list of integers >= 0 (0 = integral action) "
                          "within the 64-bit range")
    if len(set(raw)) != len(raw):
        raise ConfigError(f"{name}: harmonics must be distinct, got {raw}")
    return tuple(raw)


def _frequencies(im: Section) -> list[float]:
    """`frequency_<unit>`: one fundamental, or a list of them (distinct, > 0), in rad/s."""
    hit = im._unit_key("frequency", "angular_frequency")
    if hit is None or not isinstance(im.data[hit[0]], list):
        return [im.quantity("frequency", "angular_frequency", positive=True)]
    name = im.key_path(hit[0])
    freqs = im.quantities("frequency", "angular_frequency")
    if not freqs:
        raise ConfigError(f"{name}: expected at least one frequency")
    for i, w in enumerate(freqs):
        check_number(f"{name}[{i}]", w, positive=True)
    if len(set(freqs)) != len(freqs):
        raise ConfigError(f"{name}: the fundamentals must be distinct, got {freqs}")
    return freqs


def _harmonics_per_fundamental(harm: Section, axis: str, n: int) -> list[tuple[int, ...]]:
    """One axis' harmonics for each of `n` fundamentals: a list of integers (the harmonics
    of every fundamental, 0 = integral action once) or one such list per fundamental."""
    raw = harm.raw(axis, [0, 1])
    name = f"{harm.where}.{axis}"
    if isinstance(raw, list) and raw and all(isinstance(r, list) for r in raw):
        if len(raw) != n:
            raise ConfigError(f"{name}: expected one list of harmonics per fundamental ({n}), "
                              f"got {len(raw)}")
        sub = Section({str(i): r for i, r in enumerate(raw)}, name)
        per = [_harmonic_list(sub, str(i), [], f"{name}[{i}]") for i in range(n)]
        if any(0 in hs for hs in per[1:]):
            raise ConfigError(f"{name}: integral action (0) goes with the first fundamental")
        return per
    first = _harmonic_list(harm, axis, [0, 1])
    return [first] + [tuple(h for h in first if h) for _ in range(n - 1)]


def _internal_model(sec: Section) -> InternalModelSpec | None:
    if not sec.has("internal_model") or sec.data["internal_model"] is None:
        sec.raw("internal_model", None)
        return None
    im = sec.section("internal_model")
    d = InternalModelSpec(1.0, {})
    freqs = _frequencies(im)
    freq = freqs[0]
    harm = im.section("harmonics", {})
    per = {a: _harmonics_per_fundamental(harm, a, len(freqs)) for a in AXES}
    harm.finish()
    harmonics = {a: per[a][0] for a in AXES}
    also = tuple((w, {a: per[a][k] for a in AXES}) for k, w in enumerate(freqs) if k)
    band = None
    if im.has("adaptive") and im.data["adaptive"] is not None:
        ad = im.section("adaptive")
        band = (ad.quantity("min_frequency", "angular_frequency", positive=True),
                ad.quantity("max_frequency", "angular_frequency", positive=True))
        ad.finish()
        if len(freqs) > 1:
            raise ConfigError(f"{im.where}.adaptive: tracks one fundamental, not "
                              f"{len(freqs)}")
        if not band[0] <= freq <= band[1]:
            raise ConfigError(f"{im.where}.adaptive: the band must hold the initial frequency "
                              f"({band[0]:g} <= {freq:g} <= {band[1]:g} rad/s)")
    else:
        im.raw("adaptive", None)
    spec = InternalModelSpec(
        freq, harmonics,
        convergence=im.number("convergence", d.convergence, positive=True, max=1.0),
        integral_convergence=im.number("integral_convergence", d.integral_convergence,
                                       positive=True, max=1.0),
        saturation_gradient=im.number("saturation_gradient", d.saturation_gradient,
                                      positive=True),
        adaptive_band_rad_s=band, also=also,
        harmonic_anti_windup=im.string("harmonic_anti_windup", d.harmonic_anti_windup,
                                       choices=HARMONIC_ANTI_WINDUP))
    im.finish()
    return spec


def _contour(sec: Section, unit_default: str) -> PidGains | ContourModelSpec | None:
    """`contour:` of an H-infinity controller: {type: pid, ...} or {type: internal_model}."""
    if not sec.has("contour") or sec.data["contour"] is None:
        sec.raw("contour", None)
        return None
    cs = sec.section("contour")
    kind = cs.string("type", choices=("pid", "internal_model"))
    if kind == "pid":
        return _gains(cs, cs.string("gain_unit", unit_default, choices=tuple(GAIN_UNITS)))
    d = ContourModelSpec()
    axes = cs.raw("axes", list(d.axes))
    if not isinstance(axes, list) or not axes or not all(a in AXES for a in axes):
        raise ConfigError(f"{cs.where}.axes: expected a non-empty list of x, y, z")
    harmonics = _harmonic_list(cs, "harmonics", list(d.harmonics))
    if 0 in harmonics:
        raise ConfigError(f"{cs.where}.harmonics: harmonics of the contour model are >= 1")
    spec = ContourModelSpec(harmonics, cs.number("convergence", d.convergence, positive=True,
                                                 max=1.0), tuple(axes))
    cs.finish()
    return spec


def parse_controller(sec: Section, rate_hz: float, machine: MachineModel) -> ControllerSpec:
    """The `controller:` section of a scenario (rate and machine: for experiment design)."""
    kind = sec.string("type", choices=("hinf", "ccpid", "pid", "excitation"))
    if kind == "excitation":
        spec: ControllerSpec = _parse_excitation(sec, rate_hz, machine)
    elif kind == "hinf":
        spec = HinfSpec(
            file=sec.string("file", "published_hinf"),
            discretization=sec.string("discretization", "tustin", choices=("tustin", "zoh")),
            reduce_above_rad_s=sec.optional_number("reduce_above_rad_s", positive=True),
            anti_windup=sec.boolean("anti_windup", False),
            feedforward=_feedforward(sec),
            internal_model=_internal_model(sec),
            contour=_contour(sec, "V/mm"),
        )
        path = shipped_controller_path(spec.file)
        missing = [a for a in AXES if a not in load_controller_file(path)]
        if missing:
            raise ConfigError(f"{sec.where}.file: {path} has no controller for axis "
                              f"{', '.join(missing)}")
        im = spec.internal_model
        if isinstance(spec.contour, ContourModelSpec) and (
                im is None or im.adaptive_band_rad_s is not None):
            raise ConfigError(f"{sec.where}.contour: an internal-model contour needs the "
                              "controller's internal_model at a stated (not adaptive) frequency")
        if spec.internal_model is not None:
            try:  # design now: a frequency above Nyquist is the scenario's error
                for a in AXES:
                    build_axis_controller(spec, a, rate_hz, machine.axes[a].command_limit_v,
                                          machine)
            except ValueError as exc:
                raise ConfigError(f"{sec.where}.internal_model: {exc}") from None
    else:
        unit = sec.string("gain_unit", "V/mm", choices=tuple(GAIN_UNITS))
        axes_sec = sec.section("axes", {})
        axes = {a: _gains(axes_sec.section(a, {}), unit, THESIS_PID[a]) for a in AXES}
        axes_sec.finish()
        contour = _gains(sec.section("contour", {}), unit, THESIS_CC) if kind == "ccpid" else None
        spec = PidSpec(axes, contour, sec.boolean("anti_windup", True), unit,
                       feedforward=_feedforward(sec))
    sec.finish()
    return spec


AxisController = (LtiAxisController | PlugInController | AdaptivePlugInController
                  | PidController | Excited)


def build_axis_controller(spec: ControllerSpec, axis: str, rate_hz: float, limit_v: float,
                          machine: MachineModel | None = None) -> AxisController:
    """The per-tick feedback law of one axis: `step(error_m, feedforward_v) -> (u_v, sat)`.

    `machine` (the plant model) is needed to design internal models.
    """
    if isinstance(spec, ExcitationSpec):
        law = PidController(spec.hold[axis], rate_hz, limit_v, anti_windup=False)
        signals = spec.signals
        return Excited(law, signals[axis].table(spec.n_ticks)) if axis in signals else law
    if isinstance(spec, HinfSpec):
        system = load_controller_file(shipped_controller_path(spec.file))[axis]
        lti = LtiAxisController(system, rate_hz, spec.discretization, spec.reduce_above_rad_s,
                                limit_v, spec.anti_windup)
        im = spec.internal_model
        if im is None or not (im.harmonics[axis] or im.further(axis)):
            return lti
        if machine is None:
            raise ValueError("an internal model is designed on the plant model: pass machine")
        plant = machine.axes[axis].discrete(rate_hz)
        if im.adaptive_band_rad_s is not None:
            return AdaptivePlugInController(lti.discrete, plant, im, im.harmonics[axis],
                                            im.adaptive_band_rad_s, limit_v, spec.anti_windup)
        bank = design_bank(plant, lti.discrete, im.frequency_rad_s, im.harmonics[axis],
                           im.convergence, im.integral_convergence, im.saturation_gradient,
                           im.further(axis), im.harmonic_anti_windup)
        return PlugInController(lti.discrete, bank, limit_v, spec.anti_windup)
    return PidController(spec.axes[axis], rate_hz, limit_v, spec.anti_windup)


def build_axis_law(spec: ControllerSpec, axis: str, rate_hz: float,
                   machine: MachineModel) -> AxisLaw:
    """What the offline loop and the axis node step: feedback, feedforward, CC semantics."""
    limit = machine.axes[axis].command_limit_v
    feedback = build_axis_controller(spec, axis, rate_hz, limit, machine)
    ff = None
    if getattr(spec, "feedforward", None) == "model_inverse":
        m = machine.axes[axis]
        ff = ModelInverseFeedforward(*feedforward_model(m.num, m.den), rate_hz)
    reference = isinstance(spec, HinfSpec) and isinstance(spec.contour, ContourModelSpec)
    return AxisLaw(feedback, ff, reference)


def build_cross_coupling(spec: ControllerSpec, rate_hz: float, limit_v: float,
                         machine: MachineModel | None = None
                         ) -> CrossCoupling | ReferenceCrossCoupling | None:
    """The CC controller of a cross-coupled spec (PID, or internal model), else None."""
    contour = getattr(spec, "contour", None)
    if isinstance(contour, PidGains):
        return CrossCoupling(contour, rate_hz, limit_v)
    if isinstance(contour, ContourModelSpec) and isinstance(spec, HinfSpec):
        if machine is None or spec.internal_model is None:
            raise ValueError("an internal-model cross-coupling needs the machine model and the "
                             "controller's internal model")
        loops = {}
        for a in contour.axes:
            law = build_axis_controller(spec, a, rate_hz, machine.axes[a].command_limit_v,
                                        machine)
            loops[a] = (machine.axes[a].discrete(rate_hz), law.discrete)  # type: ignore[union-attr]
        return ReferenceCrossCoupling(loops, spec.internal_model.frequency_rad_s, contour,
                                      1.0 / rate_hz)
    return None
