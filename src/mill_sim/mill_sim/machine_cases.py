"""The machines commissioning is checked on: the shipped one and variations of it.

Each `Case` is a simulated machine (a machine model derived from the shipped one) and the
disturbance it runs under, both unknown to commissioning (the harness that runs a case is
the only one that knows them). The set covers what a user's machine differs in: gains and
poles moved by 30 % either way, a lightly damped structural mode, stick-slip friction,
+-6 V amplifiers, a tone at another frequency, two tones, measurement noise. Each case
states its goal: Ec within `ratio` x the floor of the true machine (of the benchmark's run
from rest, `mill_sim.floor.Floor.from_rest_um`), or within the floor plus `margin_um` where
the floor is below `small_floor_um` (an internal model converges from rest).

Poles and zeros are moved by scaling time: G'(s) = g G(s / f) moves every root by the
factor f and multiplies the DC gain by g.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from mill_common.contract import AXES
from mill_common.machine import (
    AxisModel,
    Friction,
    MachineModel,
    load_machine_model,
    machine_model_text,
)

__all__ = ["Case", "CASES", "case_names", "get_case", "moved", "with_mode", "write_case"]

TONE75 = "- {type: sinusoid, amplitude_um: 100, frequency_rad_s: 75, axes: [x, y, z]}\n"


@dataclass(frozen=True)
class Case:
    """One machine of the set: its model, its disturbance (scenario `disturbance:` list,
    YAML) and its goal."""

    name: str
    description: str
    model: MachineModel
    disturbance: str
    ratio: float = 1.5
    margin_um: float = 1.5
    small_floor_um: float = 3.0

    def goal_um(self, floor_um: float) -> float:
        """The largest Ec (um) that meets the case's goal for this floor (um)."""
        if floor_um < self.small_floor_um:
            return floor_um + self.margin_um
        return self.ratio * floor_um


def moved(ax: AxisModel, pole_factor: float, gain_factor: float) -> AxisModel:
    """The axis with every pole and zero times `pole_factor` and its gain times
    `gain_factor` (G'(s) = g G(s / f), coefficients normalised to a monic denominator)."""
    num = np.asarray(ax.num, float)
    den = np.asarray(ax.den, float)
    f = float(pole_factor)
    # G(s/f): the coefficient of s^k is divided by f^k
    num = num / f ** np.arange(len(num) - 1, -1, -1)
    den = den / f ** np.arange(len(den) - 1, -1, -1)
    num, den = gain_factor * num / den[0], den / den[0]
    return replace(ax, num=tuple(float(c) for c in num), den=tuple(float(c) for c in den))


def with_mode(ax: AxisModel, w_rad_s: float, zeta: float) -> AxisModel:
    """The axis in series with a lightly damped mode of unit DC gain
    (w^2 / (s^2 + 2 zeta w s + w^2))."""
    mode = np.array([1.0, 2.0 * zeta * w_rad_s, w_rad_s ** 2])
    num = np.asarray(ax.num, float) * w_rad_s ** 2
    den = np.polymul(np.asarray(ax.den, float), mode)
    return replace(ax, num=tuple(float(c) for c in num), den=tuple(float(c) for c in den))


def _machine(name: str, axes: dict[str, AxisModel], base: MachineModel) -> MachineModel:
    return MachineModel(f"commissioning case {name}", axes, base.source)


def _cases() -> dict[str, Case]:
    base = load_machine_model()
    ax = base.axes

    def each(fn: Callable[[AxisModel], AxisModel]) -> dict[str, AxisModel]:
        return {a: fn(ax[a]) for a in AXES}

    cases = [
        Case("shipped", "the shipped machine, 100 um at 75 rad/s", base, TONE75),
        Case("moved_up", "poles x1.3 (X, Z) and x0.7 (Y); gains x0.7 (X) and x1.3 (Y, Z)",
             _machine("moved_up", {"x": moved(ax["x"], 1.3, 0.7), "y": moved(ax["y"], 0.7, 1.3),
                                   "z": moved(ax["z"], 1.3, 1.3)}, base), TONE75),
        Case("moved_down", "poles x0.7 (X, Z) and x1.3 (Y); gains x1.3 (X) and x0.7 (Y, Z)",
             _machine("moved_down", {"x": moved(ax["x"], 0.7, 1.3),
                                     "y": moved(ax["y"], 1.3, 0.7),
                                     "z": moved(ax["z"], 0.7, 0.7)}, base), TONE75),
        Case("mode_y", "a structural mode on Y: 300 rad/s, damping 0.03, unit DC gain",
             _machine("mode_y", {**ax, "y": with_mode(ax["y"], 300.0, 0.03)}, base), TONE75),
        Case("stick_slip", "stick-slip friction on every axis: 0.05 V static, 0.03 V Coulomb",
             _machine("stick_slip", each(lambda a: replace(
                 a, friction=Friction(0.05, 0.03))), base), TONE75),
        Case("amp_6v", "+-6 V amplifiers", _machine("amp_6v", each(lambda a: replace(
            a, command_limit_v=6.0)), base), TONE75),
        Case("tone_40", "the shipped machine, 100 um at 40 rad/s", base,
             "- {type: sinusoid, amplitude_um: 100, frequency_rad_s: 40, axes: [x, y, z]}\n"),
        Case("two_tones", "the shipped machine, 60 um at 50 rad/s and 30 um at 130 rad/s",
             base,
             "- {type: sinusoid, amplitude_um: 60, frequency_rad_s: 50, axes: [x, y, z]}\n"
             "- {type: sinusoid, amplitude_um: 30, frequency_rad_s: 130, axes: [x, y, z]}\n"),
        Case("noise", "the shipped machine, 100 um at 75 rad/s and 0.05 um RMS noise "
             "(100 Hz band)", base,
             TONE75 + "- {type: noise, rms_um: 0.05, bandwidth_hz: 100}\n"),
    ]
    return {c.name: c for c in cases}


CASES: dict[str, Case] = _cases()


def case_names() -> list[str]:
    """The cases' names, in the set's order."""
    return list(CASES)


def get_case(name: str) -> Case:
    """The case called `name` (KeyError names the known ones)."""
    try:
        return CASES[name]
    except KeyError:
        raise KeyError(f"no commissioning case {name!r} (known: {', '.join(CASES)})") from None


def write_case(case: Case, directory: Path) -> tuple[Path, Path]:
    """Write the case's machine model and disturbance files into `directory`; return
    (model file, disturbance file)."""
    directory.mkdir(parents=True, exist_ok=True)
    model = directory / f"{case.name}_machine.yaml"
    dist = directory / f"{case.name}_disturbance.yaml"
    model.write_text(machine_model_text(case.model, case.model.description))
    dist.write_text(case.disturbance)
    load_machine_model(model)  # the file reads back
    return model, dist
