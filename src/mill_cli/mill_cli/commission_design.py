"""Commissioning, the design side: controllers from the identified model, gated on it and
on plants drawn from its uncertainty; the benchmark scenario that runs them; the floor.

Per axis the H-infinity core (`mill_control.synthesis`) with the weights of
`mill_control.design_rule` (the crossover as high as delay, band, noise and lightly damped
modes allow, lowered by 0.8 until the margins hold), inside the project's laws as the
scenarios configure them (`contour_best_disturbed`): the model-inverse feedforward (where
every identified axis has a relative degree of at most 2 once its structural modes are
dropped, `feedforward_model`: it needs no jerk), integral action and internal models at the
measured tones (plug-in K (1 + R), anti-windup under the clamp: per axis the resonators'
saturation gradient where they contract under a clamp that holds, else conditioning; tones
that are not harmonics of one another each get their fundamental, `internal_models`), and
with a tone the internal-model cross-coupling on X and Y that turns what Z cannot cancel
into a lag along the path. Gate, in order: every axis loop K (1 + R) on the identified
model (phase margin >= 40 deg, modulus margin >= 0.5, the gate's gain margin); the
benchmark scenario's own gate (`gate_scenario`: every loop, the cross-coupled one too, at
the project's thresholds and modulus margin >= 0.5; a cross-coupled loop that fails gets a
slower contour model, down to none); a dry run of the benchmark on the identified model
under the measured disturbance at four phases of it (no trip: the start's transient under
the command clamp is nonlinear, which no margin judges); every axis loop stable on each
plant drawn from the model's uncertainty (their worst margins reported). An axis that fails
gets its next lower crossover.

Everything here takes the identified models (and the interface's limits), never the
machine's model.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from mill_common.console import log
from mill_common.contract import AXES
from mill_common.machine import AxisModel, Friction, MachineModel, write_machine_model
from mill_control.design_rule import (
    DesignRule,
    crossover_candidates,
    crossover_limits,
    design_plant,
    design_weights,
    lightly_damped_modes,
    sample_plants,
    synthesis_plant,
)
from mill_control.feedforward import feedforward_model
from mill_plant.ident_tones import Tone, harmonic_number
from mill_sim.machine_runner import Interface

__all__ = ["IM_DEFAULTS", "identified_machine", "benchmark_text", "AxisDesign",
           "DesignResult", "design_controllers", "internal_model_harmonics", "internal_models"]

# The internal models' settings (contour_best_disturbed's) and the contour model's (its
# convergence the ContourModelSpec default, 0.03: faster out of the start transient).
IM_DEFAULTS = {"convergence": 0.05, "integral_convergence": 0.01, "saturation_gradient": 30,
               "harmonic_anti_windup": "auto"}
CONTOUR_AXES = ("x", "y")
CONTOUR_DEFAULTS = {"harmonics": [1, 3], "axes": list(CONTOUR_AXES)}
# the contour model's convergence, first to last tried (0.03: the ContourModelSpec default,
# faster out of the start's transient than contour_best's 0.01); none when all fail
CONTOUR_CONVERGENCES = (0.03, 0.01, 0.003)
BENCHMARK_PATH = {"type": "inclined_circle", "diameter_mm": 5, "inclination_deg": 45,
                  "axis": "x", "start_mm": [0, 0, 0]}
BENCHMARK_LIMITS = {"feed_mm_s": 1.6, "acceleration_mm_s2": 5, "jerk_mm_s3": 50}
BENCHMARK_FOLLOWING_ERROR_MM = 1.0
GAMMA_FACTOR = 1.01
DRY_RUN_PHASES_DEG = (0.0, 90.0, 180.0, 270.0)
MAX_FEEDFORWARD_DEGREE = 2  # the model-inverse feedforward's (the setpoint has no jerk)
MAX_ATTEMPTS = 12


def identified_machine(models: Mapping[str, tuple[np.ndarray, np.ndarray]],
                       interface: Interface, description: str,
                       friction: Mapping[str, Friction | None] | None = None) -> MachineModel:
    """A machine model of the identified axes (num/den in m/V) with the interface's command
    limits, encoders and travel, and the friction identified per axis (None: none)."""
    axes = {}
    for i, a in enumerate(AXES):
        num, den = models[a]
        axes[a] = AxisModel(a, tuple(float(c) for c in num), tuple(float(c) for c in den),
                            interface.command_limit_v[i], interface.encoder_resolution_m[i],
                            interface.travel_min_m[i], interface.travel_max_m[i],
                            (friction or {}).get(a))
    return MachineModel(description, axes, "")


def internal_models(tones: Sequence[Tone], noise_m: Sequence[float], rate_hz: float
                    ) -> list[tuple[float, dict[str, list[int]]]]:
    """The internal model's fundamentals (rad/s) and per axis their harmonics (0 = integral
    action, with the first): the strongest tone is the first fundamental, each tone at a
    harmonic of none before it starts the next; a tone counts on an axis where its
    amplitude is above 3 x the axis' noise. Without a tone, integral action alone."""
    if not tones:
        return [(1.0, {a: [0] for a in AXES})]
    out: list[tuple[float, dict[str, list[int]]]] = []
    placed: set[int] = set()
    for n, lead in enumerate(tones):
        if n in placed:
            continue
        w1 = lead.frequency_rad_s
        hs: dict[str, list[int]] = {a: [0] if not out else [] for a in AXES}
        for m, t in enumerate(tones):
            h = harmonic_number(t.frequency_rad_s, w1)
            if m in placed or h is None or h * w1 >= math.pi * rate_hz:
                continue
            placed.add(m)
            for i, a in enumerate(AXES):
                if t.amplitude_m[i] > max(3.0 * noise_m[i], 1e-8) and h not in hs[a]:
                    hs[a].append(h)
        if not out or any(hs.values()):
            out.append((w1, {a: sorted(v) for a, v in hs.items()}))
    return out


def internal_model_harmonics(tones: Sequence[Tone], noise_m: Sequence[float],
                             rate_hz: float) -> tuple[float, dict[str, list[int]]]:
    """(fundamental rad/s, per axis the harmonics: 0 = integral action) of the internal
    model's first fundamental (`internal_models`)."""
    return internal_models(tones, noise_m, rate_hz)[0]


def benchmark_text(model_file: Path, controller_file: Path, rate_hz: float,
                   fundamental_rad_s: float, harmonics: Mapping[str, list[int]],
                   contour: float | None, feedforward: bool = True, tones: Sequence[Tone] = (),
                   noise_m: Sequence[float] = (0.0, 0.0, 0.0),
                   rule: DesignRule | None = None,
                   also: Sequence[tuple[float, Mapping[str, list[int]]]] = ()) -> str:
    """The inclined-circle benchmark with the commissioned controllers (scenario YAML);
    `contour`: the contour model's convergence (None: no contour model); `tones`/`noise_m`:
    the measured disturbance, for a simulated replay (`millctl run`); `also`: further
    fundamentals of the internal model and their harmonics per axis."""
    r = rule or DesignRule()
    if also:  # several fundamentals: a list, and per axis one list of harmonics each
        im: dict[str, Any] = {
            "frequency_rad_s": [float(fundamental_rad_s)] + [float(w) for w, _ in also],
            "harmonics": {a: [list(harmonics[a])] + [list(hs[a]) for _, hs in also]
                          for a in AXES}}
    else:
        im = {"frequency_rad_s": float(fundamental_rad_s),
              "harmonics": {a: list(harmonics[a]) for a in AXES}}
    controller: dict[str, Any] = {
        "type": "hinf", "file": str(controller_file), "discretization": "tustin",
        "anti_windup": True,
        "feedforward": {"type": "model_inverse"} if feedforward else None,
        "internal_model": {**im, **IM_DEFAULTS}}
    if contour is not None:
        controller["contour"] = {"type": "internal_model", **CONTOUR_DEFAULTS,
                                 "convergence": float(contour)}
    doc: dict[str, Any] = {
        "description": "the inclined circle with the commissioned controllers "
                       "(millctl commission)",
        "rate_hz": float(rate_hz), "seed": 0, "machine": str(model_file),
        "path": dict(BENCHMARK_PATH), "limits": dict(BENCHMARK_LIMITS),
        "controller": controller,
        "gate": {"min_modulus_margin": r.min_modulus_margin},
        "safety": {"following_error_mm": BENCHMARK_FOLLOWING_ERROR_MM},
    }
    dist = []
    for t in tones:
        for i, a in enumerate(AXES):
            if t.amplitude_m[i] > 0:
                dist.append({"type": "sinusoid", "amplitude_um": t.amplitude_m[i] * 1e6,
                             "frequency_rad_s": t.frequency_rad_s,
                             "phase_deg": math.degrees(t.phase_rad[i]), "axes": [a]})
    for i, a in enumerate(AXES):
        if noise_m[i] > 0:
            dist.append({"type": "noise", "rms_um": noise_m[i] * 1e6,
                         "bandwidth_hz": rate_hz / 4.0, "axes": [a]})
    if dist:
        doc["disturbance"] = dist
    head = ("# Written by millctl commission: the commissioned controllers on the inclined "
            "circle.\n# The disturbance is the one measured on the machine (a replay on the "
            "identified model).\n")
    return head + yaml.safe_dump(doc, sort_keys=False, width=10_000)


def without_disturbance(text: str) -> str:
    """The scenario text without its `disturbance:` (a machine brings its own)."""
    from mill_common.config import _Loader

    doc = yaml.load(text, Loader=_Loader)
    doc.pop("disturbance", None)
    return yaml.safe_dump(doc, sort_keys=False, width=10_000)


@dataclass
class AxisDesign:
    """One axis' design: the crossover limits and the candidates tried (rad/s), the
    synthesis, the gate's figures on the identified model and the worst over the samples."""

    limits: dict[str, float]
    modes_rad_s: list[float]
    tried: list[float] = field(default_factory=list)
    crossover_target_rad_s: float = math.nan
    synthesis: Any = None
    figures: Any = None
    worst: dict[str, float] = field(default_factory=dict)


@dataclass
class DesignResult:
    axes: dict[str, AxisDesign]
    fundamental_rad_s: float
    harmonics: dict[str, list[int]]
    contour: float | None  # the contour model's convergence (None: none)
    feedforward: bool
    samples: int
    stable_fraction: float
    gate: dict[str, Any]
    cross_coupled: dict[str, Any] | None
    also: list[tuple[float, dict[str, list[int]]]] = field(default_factory=list)


def _robust(scn: Any, models: Mapping[str, Any], idents: Mapping[str, Any], samples: int,
            seed: int) -> tuple[dict[str, float], dict[str, dict[str, float]]]:
    """Per axis: the share of sampled plants whose loop is stable and the worst margins
    over them (the controller as the scenario builds it, K (1 + R), designed on the
    identified model)."""
    from mill_common.lti import modal_from_tf
    from mill_control.gate import GateThresholds, check_axis
    from mill_control.specs import build_axis_controller

    rng = np.random.default_rng(seed)
    dt = 1.0 / scn.rate_hz
    th = GateThresholds(min_gain_margin_db=0.0, min_phase_margin_deg=-math.inf)
    stable, worst = {}, {}
    for a in AXES:
        ctrl = build_axis_controller(scn.controller, a, scn.rate_hz,
                                     scn.machine.axes[a].command_limit_v, scn.machine)
        res = idents[a]
        num, den = models[a]
        lo, hi = res.band_rad_s
        n_ok, pm, gm, mm = 0, math.inf, math.inf, math.inf
        for nm, dn in sample_plants(num, den, _sigmas(res.pole_uncertainty, den),
                                    _sigmas(res.zero_uncertainty, num), math.sqrt(lo * hi),
                                    samples, rng):
            rep = check_axis(modal_from_tf(nm, dn).discretize(dt, "zoh"),
                             ctrl.discrete, th, axis=a)  # type: ignore[union-attr]
            f = rep.axes[a]
            if f.pole_radius < th.max_pole_radius:
                n_ok += 1
                pm, mm = min(pm, f.phase_margin_deg), min(mm, f.modulus_margin)
                gm = min(gm, abs(f.gain_margin_db))
        stable[a] = n_ok / samples
        worst[a] = {"phase_margin_deg": pm, "gain_margin_db": gm, "modulus_margin": mm}
    return stable, worst


def _dry_runs(text: str, model: MachineModel, tones: Sequence[Tone], noise_m: Sequence[float],
              rate_hz: float) -> set[str]:
    """The axes that trip when the benchmark runs on the identified model under the
    measured disturbance, its fundamental at each of DRY_RUN_PHASES_DEG (the start's
    transient under the clamp depends on where in its cycle the disturbance is)."""
    from mill_sim.machine_runner import Experiment, SimulatedMachine

    bench = Experiment("dry run", without_disturbance(text))
    failed: set[str] = set()
    for shift in DRY_RUN_PHASES_DEG:
        terms = [t.advanced(math.radians(shift) * t.frequency_rad_s / tones[0].frequency_rad_s)
                 for t in tones]
        machine = SimulatedMachine(model, _terms(terms, noise_m, rate_hz), rate_hz=rate_hz)
        try:
            rec = machine.run(bench, None)
        except ValueError as exc:  # a law's output went NaN: the loop ran away
            log(f"commission: dry run at {shift:g} deg: {exc}")
            return set(AXES)
        for f in rec.faults:  # a machine-wide fault names no axis: every axis's then
            failed |= {f["axis"]} if f["axis"] else set(AXES)
        if failed:
            log(f"commission: dry run at {shift:g} deg trips axis {', '.join(sorted(failed))}")
            return failed
    return failed


def _terms(tones: Sequence[Tone], noise_m: Sequence[float], rate_hz: float) -> list[Any]:
    """Disturbance terms of measured tones and noise (mill_plant.disturbance)."""
    from mill_plant.disturbance import Noise, Sinusoid

    out: list[Any] = []
    for t in tones:
        for i, a in enumerate(AXES):
            if t.amplitude_m[i] > 0:
                out.append(Sinusoid(t.amplitude_m[i], t.frequency_rad_s, t.phase_rad[i], (a,)))
    for i, a in enumerate(AXES):
        if noise_m[i] > 0:
            out.append(Noise(noise_m[i], rate_hz / 4.0, (a,)))
    return out


def _sigmas(sigma: np.ndarray, coeffs: np.ndarray) -> np.ndarray:
    """The uncertainties of a model's roots when they match its roots (design_plant moves
    undetermined poles: their uncertainty is then the floor's)."""
    n = len(np.trim_zeros(np.asarray(coeffs, float), "f")) - 1
    return np.asarray(sigma) if len(sigma) == n else np.zeros(n, complex)


def _synthesize_next(a: str, cands: Any, ax: AxisDesign, model: tuple[np.ndarray, np.ndarray],
                     limit_v: float, r: DesignRule) -> Any:
    """The synthesis at the axis' next crossover candidate that slycot solves."""
    from mill_control.synthesis import SynthesisError, synthesize

    while True:
        try:
            wc = next(cands)
        except StopIteration:
            raise ValueError(f"axis {a}: no crossover down to {r.min_crossover_rad_s:g} rad/s "
                             f"passes (tried {', '.join(f'{w:.3g}' for w in ax.tried)})"
                             ) from None
        ax.tried.append(wc)
        num, den = synthesis_plant(*model, wc, r)
        try:
            res = synthesize([c * 1e6 for c in num], list(den),
                             design_weights(wc, limit_v, r), gamma_factor=GAMMA_FACTOR,
                             time_limit_s=60.0)
        except SynthesisError as exc:
            log(f"commission: design {a} at {wc:.3g} rad/s: {exc}")
            continue
        ax.crossover_target_rad_s = wc
        return res


def _axis_loops(scn: Any, models: Mapping[str, tuple[np.ndarray, np.ndarray]],
                r: DesignRule) -> set[str]:
    """The axes whose loop K (1 + R) on the identified model misses the rule's margins
    (phase margin, modulus margin; the gate's gain margin)."""
    from mill_common.lti import modal_from_tf
    from mill_control.gate import GateThresholds, check_axis
    from mill_control.specs import build_axis_controller

    th = GateThresholds(min_phase_margin_deg=r.min_phase_margin_deg,
                        min_modulus_margin=r.min_modulus_margin)
    failed = set()
    for a in AXES:
        ctrl = build_axis_controller(scn.controller, a, scn.rate_hz,
                                     scn.machine.axes[a].command_limit_v, scn.machine)
        rep = check_axis(modal_from_tf(*models[a]).discretize(1.0 / scn.rate_hz, "zoh"),
                         ctrl.discrete, th, axis=a)  # type: ignore[union-attr]
        if not rep.ok:
            log(f"commission: design: {rep.reasons[0]}")
            failed.add(a)
    return failed


def design_controllers(idents: Mapping[str, Any], interface: Interface, tones: Sequence[Tone],
                       noise_m: Sequence[float], work: Path, samples: int, seed: int,
                       delay_ticks: int = 0, rule: DesignRule | None = None,
                       friction: Mapping[str, Friction | None] | None = None
                       ) -> tuple[DesignResult, dict[str, tuple[np.ndarray, np.ndarray]]]:
    """Design every axis (see the module docstring) into `work` (identified_model.yaml with
    the identified `friction`, controllers.yaml, a benchmark scenario); returns the result
    and the design models."""
    from mill_control.gate import GateError
    from mill_control.synthesis import write_controller_file
    from mill_sim.scenario import parse_scenario
    from mill_sim.scenario_gate import gate_scenario

    r = rule or DesignRule()
    rate = interface.rate_hz
    models = {a: design_plant(idents[a].num, idents[a].den, *idents[a].band_rad_s)
              for a in AXES}
    model = identified_machine(models, interface, "identified by millctl commission", friction)
    model_file = write_machine_model(model, work / "identified_model.yaml", model.description)
    (w1, harmonics), *also = internal_models(tones, noise_m, rate)
    contour = bool(tones)  # the contour model needs a tone
    feedforward = all(len(d) - len(n) <= MAX_FEEDFORWARD_DEGREE for n, d in (
        feedforward_model(*m) for m in models.values()))
    if not feedforward:
        log(f"commission: no model-inverse feedforward: an identified axis has a relative "
            f"degree above {MAX_FEEDFORWARD_DEGREE}")
    axes: dict[str, AxisDesign] = {}
    cands = {}
    for i, a in enumerate(AXES):
        lim = crossover_limits(model.axes[a].continuous().freqresp, rate, delay_ticks,
                               idents[a].band_rad_s[1], float(noise_m[i]),
                               interface.command_limit_v[i], r)
        modes = lightly_damped_modes(np.roots(models[a][1]), r.mode_damping)
        axes[a] = AxisDesign(lim, modes)
        cands[a] = crossover_candidates(lim, modes, r)
    pending = set(AXES)
    results: dict[str, Any] = {}
    ctrl_file = work / "controllers.yaml"
    scen_file = work / "benchmark_staged.yaml"
    convergences = list(CONTOUR_CONVERGENCES) if contour else []
    for attempt in range(MAX_ATTEMPTS):
        for a in sorted(pending):
            results[a] = _synthesize_next(a, cands[a], axes[a], models[a],
                                          interface.command_limit_v[AXES.index(a)], r)
        write_controller_file(results, ctrl_file, "commissioned H-infinity controllers "
                              "(millctl commission)")
        cc = convergences[0] if convergences else None
        text = benchmark_text(model_file, ctrl_file, rate, w1, harmonics, cc, feedforward,
                              rule=r, also=also)
        scen_file.write_text(text)
        scn = parse_scenario(text, "benchmark")
        failed = _axis_loops(scn, models, r)
        gate = None
        if not failed:
            try:
                gate = gate_scenario(scn)
            except GateError as exc:
                msg = str(exc)
                log(f"commission: design attempt {attempt + 1}: {msg}")
                failed = {a for a in AXES if f"axis {a} at" in msg}
                if not failed:  # the cross-coupled loop: a slower contour model, or none
                    convergences.pop(0)
                    pending = set()
                    continue
        if not failed and tones:
            failed = _dry_runs(text, model, tones, noise_m, rate)
        if not failed:
            stable, worst = _robust(scn, models, idents, samples, seed)
            for a in AXES:
                axes[a].worst = worst[a]
            failed = {a for a in AXES if stable[a] < 1.0}
            if failed:
                log(f"commission: design attempt {attempt + 1}: a sampled plant is unstable "
                    f"on axis {', '.join(sorted(failed))}")
        if not failed:
            assert gate is not None
            figs = gate.summary_dict()
            for a in AXES:
                axes[a].synthesis = results[a]
                axes[a].figures = figs["axes"][a]
            scen_file.unlink()
            frac = float(np.mean([stable[a] for a in AXES]))
            return DesignResult(axes, w1, harmonics, cc, feedforward, samples, frac,
                                figs, figs.get("cross_coupled_axes"), also), models
        pending = failed
    raise ValueError(f"no design passed the gate in {MAX_ATTEMPTS} attempts")
