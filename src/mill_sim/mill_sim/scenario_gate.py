"""The stability gate applied to a scenario before anything runs.

Each axis' discrete loop (plant by exact ZOH, the controller as it will run) is checked;
cross-coupled scenarios also get the whole 3-axis loop checked on tangents along the path.
A refused pairing raises `GateError` (one line); warnings are returned for the log.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mill_common.contract import AXES
from mill_control.gate import GateReport, check_axis, check_cross_coupled, enforce
from mill_control.pid import PidGains, pid_system
from mill_control.specs import (
    ExcitationSpec,
    PidSpec,
    build_axis_controller,
    build_cross_coupling,
)
from mill_sim.scenario import Scenario

__all__ = ["ScenarioGate", "axis_controllers", "gate_scenario"]

_TANGENT_SAMPLES = 24


@dataclass
class ScenarioGate:
    """The reports of one scenario: one per axis, then the 3-axis cross-coupled one (if any)."""

    reports: list[GateReport] = field(default_factory=list)
    cross_coupled: GateReport | None = None  # also the last of `reports`

    @property
    def warnings(self) -> list[str]:
        return [w for r in self.reports for w in r.warnings]

    def summary(self) -> str:
        return "\n".join(r.summary() for r in self.reports)

    def summary_dict(self) -> dict[str, Any]:
        """JSON figures: `axes` of the single-axis loops; `cross_coupled_axes` (cross-coupled
        scenarios only) of the 3-axis loop: worst over the tangent samples, one loop broken
        at a time."""

        def figures(r: GateReport) -> dict[str, Any]:
            return {a: {"pole_radius": f.pole_radius, "gain_margin_db": f.gain_margin_db,
                        "phase_margin_deg": f.phase_margin_deg,
                        "crossover_rad_s": f.crossover_rad_s,
                        "modulus_margin": f.modulus_margin} for a, f in r.axes.items()}

        axes: dict[str, Any] = {}
        for r in self.reports:
            if r is not self.cross_coupled:
                axes.update(figures(r))
        out = {"ok": all(r.ok for r in self.reports),
               "max_pole_radius": max((r.pole_radius for r in self.reports), default=0.0),
               "axes": axes, "warnings": self.warnings}
        if self.cross_coupled is not None:
            out["cross_coupled_axes"] = figures(self.cross_coupled)
        return out


def axis_controllers(scn: Scenario) -> dict[str, Any]:
    """Each axis' discrete controller as it will run at the scenario's rate (volts per metre
    of error): the PID law, an excitation experiment's holding law, or the LTI controller
    (internal models in their linear regime, K (1 + R))."""
    dt = 1.0 / scn.rate_hz
    spec = scn.controller
    if isinstance(spec, PidSpec):
        return {a: pid_system(spec.axes[a], dt) for a in AXES}
    if isinstance(spec, ExcitationSpec):
        return {a: pid_system(spec.hold[a], dt) for a in AXES}
    return {a: build_axis_controller(spec, a, scn.rate_hz,
                                     scn.machine.axes[a].command_limit_v,
                                     scn.machine).discrete  # type: ignore[union-attr]
            for a in AXES}


def gate_scenario(scn: Scenario) -> ScenarioGate:
    """Check every loop of the scenario at its rate; raise GateError if one is refused.

    Loops with internal models are checked in their linear regime, K (1 + R); a
    cross-coupled scenario also gets its 3-axis loop checked on tangents along the path.
    """
    dt = 1.0 / scn.rate_hz
    plants = {a: scn.machine.axes[a].discrete(scn.rate_hz) for a in AXES}
    spec = scn.controller
    ctrls = axis_controllers(scn)
    gate = ScenarioGate()
    for a in AXES:
        gate.reports.append(enforce(check_axis(plants[a], ctrls[a], scn.gate, axis=a)))
    contour = getattr(spec, "contour", None)
    if contour is not None:
        if isinstance(contour, PidGains):
            law: Any = pid_system(contour, dt)
            reference = False
        else:
            cc = build_cross_coupling(spec, scn.rate_hz, 10.0, scn.machine)
            law, reference = cc.laws, True  # type: ignore[union-attr]
        gate.cross_coupled = enforce(check_cross_coupled(
            plants, ctrls, law, gate_tangents(scn), scn.gate, reference=reference))
        gate.reports.append(gate.cross_coupled)
    return gate


def gate_tangents(scn: Scenario) -> np.ndarray:
    """The path tangents the cross-coupled loop is checked on, (n, 3): evenly spaced ticks
    (indexing evaluates a lazily sampled program at those ticks only)."""
    tangents = scn.trajectory.tangent
    idx = np.linspace(0, len(tangents) - 1, _TANGENT_SAMPLES).round().astype(int)
    return np.asarray(tangents[idx], dtype=float)
