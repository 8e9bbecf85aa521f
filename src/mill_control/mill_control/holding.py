"""The holding law of the identification experiments, found on the machine by step tests.

The near-integrating axes drift open loop, so every experiment runs under a low-gain P law
(`mill_control.pid`). Its gain is not assumed: step tests raise it on a ladder from a small
start, each axis on its own, all axes in the same test.

Rule, per axis: a test applies a reference step of `step_m` at the test's start and lasts
`window_s`; its response is judged by the measured position (the encoder reading):
- `reached`: the mean position over the last fifth of the window, as a fraction of the step;
- `overshoot`: the largest position above the step, as a fraction of it;
- `peak_v`: the largest command.
The gain is accepted when the axis reaches `min_reached` of the step without overshooting it
by more than `max_overshoot` (it holds: the loop, not the excitation, keeps it there at
low frequency); a gain that overshoots more, or commands more than `max_command_v`, is
refused and the gain before it kept (the ladder's first rung refused: the commissioning
stops); otherwise the next rung (x `ratio`). Gains in V/m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["HoldRule", "StepFigures", "step_figures", "HoldSearch"]


@dataclass(frozen=True)
class HoldRule:
    """The ladder and the acceptance thresholds (SI: V/m, m, s, V)."""

    start_v_per_m: float = 1.0
    ratio: float = math.sqrt(10.0)
    rungs: int = 8
    step_m: float = 20e-6
    window_s: float = 1.0
    min_reached: float = 0.5
    max_overshoot: float = 0.15
    max_command_v: float = 1.0


@dataclass(frozen=True)
class StepFigures:
    """One axis' response to one step test (fractions of the step; V)."""

    reached: float
    overshoot: float
    peak_v: float


def step_figures(measured_m: np.ndarray, step_m: float, command_v: np.ndarray) -> StepFigures:
    """The figures of one axis' step response (measured positions from the step on, m)."""
    y = np.asarray(measured_m, float) / step_m
    tail = y[-max(1, len(y) // 5):]
    return StepFigures(float(np.mean(tail)), float(max(0.0, np.max(y) - 1.0)),
                       float(np.max(np.abs(command_v))))


class HoldSearch:
    """The ladder of one axis: `gain` to test next, `judge(figures)` after each test,
    `done` once a gain is accepted (`accepted`) or the ladder ends (`failed`)."""

    def __init__(self, rule: HoldRule) -> None:
        self.rule = rule
        self.gain = rule.start_v_per_m
        self.rung = 0
        self.accepted: float | None = None
        self.failed: str | None = None
        self.history: list[tuple[float, StepFigures]] = []

    @property
    def done(self) -> bool:
        return self.accepted is not None or self.failed is not None

    def judge(self, fig: StepFigures) -> None:
        r = self.rule
        self.history.append((self.gain, fig))
        if fig.overshoot > r.max_overshoot or fig.peak_v > r.max_command_v:
            if self.rung == 0:
                self.failed = (f"the smallest gain {self.gain:g} V/m already overshoots a "
                               f"{r.step_m * 1e6:g} um step by {100 * fig.overshoot:.0f} % "
                               f"(command peak {fig.peak_v:.3g} V)")
            else:
                self.accepted = self.gain / r.ratio
            return
        if fig.reached >= r.min_reached:
            self.accepted = self.gain
            return
        self.rung += 1
        if self.rung >= r.rungs:
            self.failed = (f"no gain up to {self.gain:g} V/m makes the axis follow a "
                           f"{r.step_m * 1e6:g} um step to {100 * r.min_reached:.0f} % within "
                           f"{r.window_s:g} s")
            return
        self.gain *= r.ratio
