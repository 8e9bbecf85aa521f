"""The experiments of commissioning as scenario texts (what `Machine.run` executes).

Every experiment holds the axes with a P law found on the machine (`mill_control.holding`)
and states its `safety:` following error; the safe box is the `Experiment`'s. Scenario
texts carry no `machine:` and no `disturbance:` (those are the machine's). Builders:
- `hold_experiment`: the axes held at the start for a while (listening, the quiet hold);
- `step_experiment`: a reference step of every axis (the holding law's step test);
- `excitation_experiment`: multisines added to the commands of one or more axes, each on
  its own harmonics of a common period (`controller: {type: excitation, signals: ...}`).
"""

from __future__ import annotations

from collections.abc import Mapping

import yaml

from mill_common.excitation import Multisine
from mill_sim.machine_runner import Experiment, p_law, p_law_gains

__all__ = ["hold_experiment", "step_experiment", "excitation_experiment"]


def _hold(gains: Mapping[str, float]) -> dict:
    return {"gain_unit": "V/m", **p_law_gains(gains)}


def _text(doc: dict, comment: str) -> str:
    return f"# {comment}\n" + yaml.safe_dump(doc, sort_keys=False, width=10_000)


def _base(description: str, rate_hz: float, following_error_m: float) -> dict:
    return {"description": description, "rate_hz": float(rate_hz), "seed": 0,
            "safety": {"following_error_mm": following_error_m * 1e3}}


def hold_experiment(name: str, gains: Mapping[str, float], duration_s: float, rate_hz: float,
                    box_m: float, following_error_m: float) -> Experiment:
    """The axes held at the start by P laws (`gains`: V/m per axis) for `duration_s`."""
    doc = _base(f"commissioning: {name}, the axes held at the start", rate_hz,
                following_error_m)
    doc.update({"path": {"type": "hold"}, "duration_s": float(duration_s),
                "controller": p_law(gains)})
    return Experiment(name, _text(doc, "commissioning experiment (millctl commission)"), box_m,
                      gains)


def step_experiment(name: str, gains: Mapping[str, float], step_m: float, duration_s: float,
                    rate_hz: float, box_m: float, following_error_m: float) -> Experiment:
    """A reference step of `step_m` on every axis at once (a line to start + step, planned
    with limits that make it a step within about 3 ms), then held to `duration_s`."""
    doc = _base(f"commissioning: {name}, a {step_m * 1e6:g} um step of every axis", rate_hz,
                following_error_m)
    d = step_m * 1e3 * (3 ** 0.5)  # the diagonal's length, mm
    doc.update({
        "path": {"type": "line", "start_mm": [0.0, 0.0, 0.0],
                 "end_mm": [step_m * 1e3] * 3},
        "limits": {"feed_mm_s": 1e3, "acceleration_mm_s2": 1e5 * max(d, 1e-3),
                   "jerk_mm_s3": 1e8 * max(d, 1e-3)},
        "duration_s": float(duration_s),
        "controller": p_law(gains)})
    return Experiment(name, _text(doc, "commissioning experiment (millctl commission)"), box_m,
                      gains)


def excitation_experiment(name: str, gains: Mapping[str, float],
                          signals: Mapping[str, Multisine], box_m: float,
                          following_error_m: float, duration_s: float | None = None,
                          settle_s: float | None = None) -> Experiment:
    """Multisines (one per excited axis, disjoint harmonics of one period) added to the
    commands of P laws holding every axis at the start."""
    first = next(iter(signals.values()))
    doc = _base(f"commissioning: {name}, multisines on axis {''.join(signals)}",
                first.rate_hz, following_error_m)
    sig: dict = {"period_ticks": first.period_ticks, "repetitions": first.repetitions,
                 "transient_periods": first.transient_periods,
                 "fade_in_ticks": first.fade_in_ticks}
    shared = ("period_ticks", "repetitions", "transient_periods", "fade_in_ticks", "rate_hz")
    for a, ms in signals.items():
        if any(getattr(ms, k) != getattr(first, k) for k in shared):
            raise ValueError("excitation_experiment: the signals must share their period")
        sig[a] = {"harmonics": [int(h) for h in ms.harmonics],
                  "amplitudes_v": [float(v) for v in ms.amplitudes_v],
                  "phases_rad": [float(v) for v in ms.phases_rad]}
    doc.update({"path": {"type": "hold"},
                "controller": {"type": "excitation", "hold": _hold(gains), "signals": sig}})
    if duration_s is not None:
        doc["duration_s"] = float(duration_s)
    return Experiment(name, _text(doc, "commissioning experiment (millctl commission)"), box_m,
                      gains, settle_s)
