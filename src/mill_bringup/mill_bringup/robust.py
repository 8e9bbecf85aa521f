"""Robustness by Monte Carlo over the plant (the service behind `millctl robust`).

Each sample scales, per axis, the plant's gain (the leading coefficient of num/den, which
sets the loop gain at crossover) and each pole (a conjugate pair by one factor) by
independent uniform factors in [1 - spread, 1 + spread]; the zeros stay. The controllers,
feedforward and internal models stay designed on the nominal model, as on a real machine
whose model is off. Every sample is gated for stability (closed-loop pole radius < 1 of the
axis loops and, cross-coupled, the 3-axis loop on tangents along the path) and the stable
ones are simulated by the offline loop (per sample: the batch simulator has no feedforward
or internal-model laws). Percentiles of the RMS errors are over the stable samples.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from mill_bringup.console import Progress, UserError, log
from mill_common.contract import AXES
from mill_common.machine import AxisModel, MachineModel

__all__ = ["perturb_machine", "run_robust", "MAX_SAMPLES", "format_robust"]

MAX_SAMPLES = 10_000
_KEYS = ("x", "y", "z", "contour")


def _perturb_axis(m: AxisModel, rng: np.random.Generator, spread: float) -> AxisModel:
    num, den = np.asarray(m.num, float), np.asarray(m.den, float)
    zeros, poles = np.roots(num), np.roots(den)
    gain = num[0] / den[0]
    factors = np.ones(len(poles))
    done = np.zeros(len(poles), bool)
    for i, p in enumerate(poles):  # one factor per real pole or conjugate pair
        if done[i]:
            continue
        f = rng.uniform(1.0 - spread, 1.0 + spread)
        pair = [j for j in range(len(poles)) if not done[j]
                and abs(poles[j] - p.conjugate()) <= 1e-9 * max(abs(p), 1.0)]
        for j in [i] + [j for j in pair if j != i][:1]:
            factors[j], done[j] = f, True
    g = gain * rng.uniform(1.0 - spread, 1.0 + spread)
    new_den = np.real(np.poly(poles * factors))
    new_num = np.real(g * np.poly(zeros)) if len(zeros) else np.array([g])
    return replace(m, num=tuple(float(c) for c in new_num),
                   den=tuple(float(c) for c in new_den))


def perturb_machine(machine: MachineModel, spread: float, rng: np.random.Generator
                    ) -> MachineModel:
    """One plant variation (see the module docstring); axes in x, y, z order."""
    return replace(machine, axes={a: _perturb_axis(machine.axes[a], rng, spread)
                                  for a in AXES})


def _radius(scn: Any, plant: MachineModel, ctrls: dict[str, Any], cc: Any) -> float:
    from mill_control.gate import closed_loop_radius
    from mill_control.pid import PidGains, pid_system

    plants = {a: plant.axes[a].discrete(scn.rate_hz) for a in AXES}
    contour = getattr(scn.controller, "contour", None)
    if contour is None:
        return closed_loop_radius(plants, ctrls)
    from mill_bringup.scenario_gate import gate_tangents

    t = gate_tangents(scn)
    if isinstance(contour, PidGains):
        return closed_loop_radius(plants, ctrls, pid_system(contour, 1.0 / scn.rate_hz), t)
    return closed_loop_radius(plants, ctrls, cc.laws, t, reference=True)


def run_robust(scenario: str, samples: int, spread: float, seed: int = 0) -> dict[str, Any]:
    """Monte Carlo of `samples` plant variations of `scenario`; the JSON document."""
    from mill_bringup.metrics import run_metrics
    from mill_bringup.offline import simulate
    from mill_bringup.scenario import load_scenario
    from mill_bringup.scenario_gate import axis_controllers
    from mill_control.specs import ExcitationSpec, build_cross_coupling

    if not 1 <= samples <= MAX_SAMPLES:
        raise UserError(f"--samples must be in 1..{MAX_SAMPLES}, got {samples}")
    if not (math.isfinite(spread) and 0.0 <= spread < 1.0):
        raise UserError(f"--spread must be in [0, 1), got {spread:g}")
    if seed < 0:
        raise UserError(f"--seed must be >= 0, got {seed}")
    scn = load_scenario(scenario)
    spec = scn.controller
    if isinstance(spec, ExcitationSpec):
        raise UserError(f"{scn.name}: an excitation experiment has no controller to study")
    ctrls = axis_controllers(scn)
    cc = build_cross_coupling(spec, scn.rate_hz, 10.0, scn.machine)
    rng = np.random.default_rng(seed)
    rms: dict[str, list[float]] = {k: [] for k in _KEYS}
    stable = 0
    progress = Progress(f"robust {scn.name}")
    for i in range(samples):
        plant = perturb_machine(scn.machine, spread, rng)
        if _radius(scn, plant, ctrls, cc) < 1.0:
            try:
                with np.errstate(all="ignore"):
                    m = run_metrics(simulate(scn, plant=plant).to_run_data(), scn.path)
            except (ValueError, OverflowError):
                m = None
            if m is not None and all(math.isfinite(m["rms_um"][k]) for k in _KEYS):
                stable += 1
                for k in _KEYS:
                    rms[k].append(m["rms_um"][k])
        progress(i + 1, samples)
    log(f"robust {scn.name}: {stable} of {samples} samples stable")

    def stats(v: list[float]) -> dict[str, float | None]:
        if not v:
            return {"p50": None, "p95": None, "max": None}
        a = np.asarray(v)
        return {"p50": float(np.percentile(a, 50)), "p95": float(np.percentile(a, 95)),
                "max": float(np.max(a))}

    return {"scenario": scn.name, "samples": samples, "spread": spread, "seed": seed,
            "stable_fraction": stable / samples, "rms_um": {k: stats(rms[k]) for k in _KEYS}}


def format_robust(doc: dict[str, Any]) -> str:
    """The robustness figures as a short table (um)."""
    lines = [f"{doc['scenario']}: {doc['samples']} plant variations, spread "
             f"+-{100 * doc['spread']:g} %, seed {doc['seed']}: stable fraction "
             f"{doc['stable_fraction']:.3f}",
             f"{'RMS um':<10} {'p50':>10} {'p95':>10} {'max':>10}"]
    for k in _KEYS:
        s = doc["rms_um"][k]
        cells = [f"{v:10.4f}" if v is not None else f"{'-':>10}" for v in
                 (s["p50"], s["p95"], s["max"])]
        lines.append(f"{'Ec' if k == 'contour' else 'E' + k:<10} " + " ".join(cells))
    return "\n".join(lines)
