"""One axis' command of a tick: feedback law, feedforward and the cross-coupling input.

`AxisLaw.step(position, velocity, acceleration, measured, correction)` is what the offline
loop and the axis nodes both call, so the arithmetic (and its order) is one:
- error e = r - y (m);
- feedforward (V, optional) from the setpoint's position, velocity and acceleration;
- the cross-coupling correction c: `command` (V, added to the command before the clamp:
  the CC-PID) or `reference` (m, added to the error: the internal-model CC);
- the feedback law's step(error, volts) clamps and returns (u V, saturated).
Without a feedforward and with a command correction this is exactly the laws' own
`step(e, c)` (no extra float operation), so the as-published rows keep their bits.
"""

from __future__ import annotations

from typing import Protocol

from mill_control.feedforward import ModelInverseFeedforward

__all__ = ["AxisLaw", "FeedbackLaw"]


class FeedbackLaw(Protocol):
    def step(self, error_m: float, feedforward_v: float = 0.0) -> tuple[float, bool]: ...


class AxisLaw:
    """Feedback law + optional model-inverse feedforward + CC correction semantics."""

    __slots__ = ("feedback", "feedforward", "reference_correction", "_observe")

    def __init__(self, feedback: FeedbackLaw, feedforward: ModelInverseFeedforward | None = None,
                 reference_correction: bool = False) -> None:
        self.feedback = feedback
        self.feedforward = feedforward
        self.reference_correction = reference_correction
        self._observe = getattr(feedback, "observe", None)  # laws that read y_k itself

    @property
    def plain(self) -> bool:
        """True when `step(r, v, a, y, c)` is exactly `feedback.step(r - y, c)` (no
        feedforward, no y_k observer, the correction in volts): a loop may call that."""
        return self._observe is None and self.feedforward is None and not (
            self.reference_correction)

    def step(self, position: float, velocity: float, acceleration: float, measured: float,
             correction: float = 0.0) -> tuple[float, bool]:
        """u_k (V, clamped) and the saturated flag for setpoint r_k and measurement y_k (m)."""
        if self._observe is not None:
            self._observe(measured)
        e = position - measured
        ff = self.feedforward
        if self.reference_correction:
            e = e + correction
            v = ff.step(position, velocity, acceleration) if ff is not None else 0.0
            return self.feedback.step(e, v)
        if ff is None:
            return self.feedback.step(e, correction)
        return self.feedback.step(e, correction + ff.step(position, velocity, acceleration))
