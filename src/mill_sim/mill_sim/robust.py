"""Robustness by Monte Carlo over the plant (the service behind `millctl robust`).

Each sample scales, per axis, the plant's gain (the leading coefficient of num/den, which
sets the loop gain at crossover) and each pole (a conjugate pair by one factor) by
independent uniform factors in [1 - spread, 1 + spread]; the zeros stay. The controllers,
feedforward and internal models stay designed on the nominal model, as on a real machine
whose model is off. Every sample is gated for stability (closed-loop pole radius < 1 of the
axis loops and, cross-coupled, the 3-axis loop on tangents along the path) and the stable
ones are simulated together by the batch loop (`mill_sim.batch`, equal to the offline
loop sample by sample; the offline loop for a sample the machine side's safety supervisor
would trip, and for laws or loads the batch does not model). A sample the supervisor trips
(a following error, the travel, a NaN command) is not a stable one: its offline run stopped
at its fault, and its first fault is reported (`sample_faults`) and counted (`tripped`,
`faults`). Percentiles of the RMS errors are over the stable samples that did not trip.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from mill_common.console import Progress, UserError, log
from mill_common.contract import AXES
from mill_common.machine import AxisModel, MachineModel

__all__ = ["perturb_machine", "run_robust", "MAX_SAMPLES", "format_robust", "all_tripped",
           "Outcome"]

MAX_SAMPLES = 10_000
_KEYS = ("x", "y", "z", "contour")
UM = 1e6
# Samples per batch run: the kept tracking error and |contour error| take 32 bytes per
# tick and sample; a group holds at most about 256 MB of them.
_GROUP_MAX = 500
_GROUP_BYTES = 256 << 20
_BYTES_PER_TICK = 32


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


class _Gate:
    """The stability check of a scenario's loops over plant variations: closed-loop pole
    radius < 1 of the axis loops and, cross-coupled, of the 3-axis loop on tangents along
    the path. The controllers (and the coupled ones per tangent) are built once."""

    def __init__(self, scn: Any) -> None:
        from mill_control.gate import coupled_controllers
        from mill_control.pid import PidGains, pid_system
        from mill_control.specs import build_cross_coupling
        from mill_sim.scenario_gate import axis_controllers, gate_tangents

        self.ctrls = axis_controllers(scn)
        self.cc_laws: Any = None
        self.coupled: list[Any] | None = None
        contour = getattr(scn.controller, "contour", None)
        if contour is not None:
            t = gate_tangents(scn)
            if isinstance(contour, PidGains):
                self.cc_laws = pid_system(contour, 1.0 / scn.rate_hz)
                self.coupled = coupled_controllers(self.ctrls, self.cc_laws, t)
            else:
                cc = build_cross_coupling(scn.controller, scn.rate_hz, 10.0, scn.machine)
                self.cc_laws = cc.laws  # type: ignore[union-attr]
                self.coupled = coupled_controllers(self.ctrls, self.cc_laws, t, reference=True)

    def stable(self, plants: dict[str, Any]) -> bool:
        """`plants`: the discrete axis plants (m/V) of one variation."""
        from mill_control.gate import closed_loop_radius

        return closed_loop_radius(plants, self.ctrls, self.cc_laws,
                                  controllers=self.coupled) < 1.0


def _rms_um(v: np.ndarray) -> float:
    """RMS (um) of one run's series as `metrics.run_metrics` computes it (the finite values,
    np.sum of their squares), so a batch sample gives the offline run's float."""
    v = v[np.isfinite(v)]
    return float(np.sqrt(float(np.sum(v * v)) / v.size)) * UM if v.size else math.nan


@dataclass(frozen=True)
class Outcome:
    """One plant variation's result: its RMS errors (um) when it is stable and ran without
    a fault; else None, with `fault` the offline run's first fault when the safety
    supervisor tripped it (t_ns, axis, code, detail), None for an unstable variation."""

    rms: dict[str, float] | None
    fault: tuple[int, str, str, str] | None = None


_UNSTABLE = Outcome(None)


def _offline_outcome(scn: Any, plant: MachineModel) -> Outcome:
    """One variation by the offline loop: its RMS errors (um), or its first fault (the run
    stopped there), or unstable (the loop failed)."""
    from mill_sim.metrics import run_metrics
    from mill_sim.offline import simulate

    try:
        with np.errstate(all="ignore"):
            log = simulate(scn, plant=plant)
            if log.faults:
                return Outcome(None, tuple(log.faults[0]))  # type: ignore[arg-type]
            m = run_metrics(log.to_run_data(), scn.path)
    except (ValueError, OverflowError):
        return _UNSTABLE
    rms = {k: m["rms_um"][k] for k in _KEYS}
    return Outcome(rms) if all(math.isfinite(v) for v in rms.values()) else _UNSTABLE


def _group_rms(scn: Any, gate: _Gate, plants: list[MachineModel],
               progress: Callable[[int], None], batch: bool = True) -> list[Outcome]:
    """Per variation its Outcome: the gate, then the batch loop (the offline loop for what
    the batch does not model, and for samples the safety supervisor would trip, for their
    fault; `batch=False`: the offline loop for every sample)."""
    from mill_sim.batch import BatchLoop

    loop: BatchLoop | None = None
    if batch:
        try:
            loop = BatchLoop.from_scenario(scn, plants, design=scn.machine)
        except ValueError:  # a law or load the batch does not model
            pass
    if loop is None:
        out = []
        for i, p in enumerate(plants):
            ok = gate.stable({a: p.axes[a].discrete(scn.rate_hz) for a in AXES})
            out.append(_offline_outcome(scn, p) if ok else _UNSTABLE)
            progress(i + 1)
        return out
    stable = [gate.stable(systems) for systems in loop.plant_systems]
    with np.errstate(all="ignore"):
        run = loop.run(keep=("tracking", "contour_magnitude"), true_contour=False,
                       progress=lambda k, n: progress(len(plants) * k // n))
    out = []
    for i, p in enumerate(plants):
        if not stable[i]:
            out.append(_UNSTABLE)
        elif run.tripped[i]:
            out.append(_offline_outcome(scn, p))
        else:
            series = [run.signals["tracking"][i][:, j] for j in range(3)]
            rms = dict(zip(_KEYS, (_rms_um(v) for v in [
                *series, run.signals["contour_magnitude"][i]])))
            out.append(Outcome(rms) if all(math.isfinite(v) for v in rms.values())
                       else _UNSTABLE)
    return out


def run_robust(scenario: str, samples: int, spread: float, seed: int = 0,
               batch: bool = True) -> dict[str, Any]:
    """Monte Carlo of `samples` plant variations of `scenario`; the JSON document.
    `batch=False`: every sample by the offline loop (the same document, for comparison)."""
    from mill_control.specs import ExcitationSpec
    from mill_sim.scenario import load_scenario

    if not 1 <= samples <= MAX_SAMPLES:
        raise UserError(f"--samples must be in 1..{MAX_SAMPLES}, got {samples}")
    if not (math.isfinite(spread) and 0.0 <= spread < 1.0):
        raise UserError(f"--spread must be in [0, 1), got {spread:g}")
    if seed < 0:
        raise UserError(f"--seed must be >= 0, got {seed}")
    scn = load_scenario(scenario)
    if isinstance(scn.controller, ExcitationSpec):
        raise UserError(f"{scn.name}: an excitation experiment has no controller to study")
    gate = _Gate(scn)
    rng = np.random.default_rng(seed)
    plants = [perturb_machine(scn.machine, spread, rng) for _ in range(samples)]
    rms: dict[str, list[float]] = {k: [] for k in _KEYS}
    stable = 0
    sample_faults: list[dict[str, Any]] = []
    progress = Progress(f"robust {scn.name}", unit="samples")
    group = max(1, min(_GROUP_MAX, _GROUP_BYTES // (_BYTES_PER_TICK * max(scn.n_ticks, 1))))
    for start in range(0, samples, group):
        chunk = plants[start:start + group]

        def done(k: int, start: int = start) -> None:  # samples of this group done
            progress(start + k, samples)

        for i, out in enumerate(_group_rms(scn, gate, chunk, done, batch), start):
            if out.rms is not None:
                stable += 1
                for k in _KEYS:
                    rms[k].append(out.rms[k])
            elif out.fault is not None:
                t_ns, axis, code, detail = out.fault
                sample_faults.append({"sample": i, "code": code, "axis": axis,
                                      "time_s": (t_ns - scn.t0_ns) * 1e-9, "detail": detail})
    counts: dict[str, int] = {}
    for f in sample_faults:
        key = f"{f['code']} {f['axis']}".strip()
        counts[key] = counts.get(key, 0) + 1
    tripped = len(sample_faults)
    log(f"robust {scn.name}: {stable} of {samples} samples stable"
        + (f", {tripped} tripped ({_counts_text(counts)})" if tripped else "")
        + (f", {samples - stable - tripped} unstable" if samples - stable - tripped else ""))

    def stats(v: list[float]) -> dict[str, float | None]:
        if not v:
            return {"p50": None, "p95": None, "max": None}
        a = np.asarray(v)
        return {"p50": float(np.percentile(a, 50)), "p95": float(np.percentile(a, 95)),
                "max": float(np.max(a))}

    return {"scenario": scn.name, "samples": samples, "spread": spread, "seed": seed,
            "stable_fraction": stable / samples, "tripped": tripped,
            "unstable": samples - stable - tripped, "faults": counts,
            "sample_faults": sample_faults, "rms_um": {k: stats(rms[k]) for k in _KEYS}}


def _counts_text(counts: dict[str, int]) -> str:
    return ", ".join(f"{k}: {n}" for k, n in counts.items())


def all_tripped(doc: dict[str, Any]) -> bool:
    """Every sample of the study was tripped by the safety supervisor (exit status 3)."""
    return doc["tripped"] == doc["samples"]


def format_robust(doc: dict[str, Any]) -> str:
    """The robustness figures as a short table (um)."""
    lines = [f"{doc['scenario']}: {doc['samples']} plant variations, spread "
             f"+-{100 * doc['spread']:g} %, seed {doc['seed']}: stable fraction "
             f"{doc['stable_fraction']:.3f}"
             + (f"; tripped {doc['tripped']} ({_counts_text(doc['faults'])})"
                if doc["tripped"] else ""),
             f"{'RMS um':<10} {'p50':>10} {'p95':>10} {'max':>10}"]
    for k in _KEYS:
        s = doc["rms_um"][k]
        cells = [f"{v:10.4f}" if v is not None else f"{'-':>10}" for v in
                 (s["p50"], s["p95"], s["max"])]
        lines.append(f"{'Ec' if k == 'contour' else 'E' + k:<10} " + " ".join(cells))
    return "\n".join(lines)
