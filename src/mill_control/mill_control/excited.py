"""An axis law with an open-loop excitation added to its output (identification runs).

u_k = law(e_k, ff_k + x_k), with x_k the excitation of tick k (V): the excitation enters
before the command clamp, like a feedforward. The law counts its own ticks (one `step` per
tick), so the offline loop and the controller node add the same x_k.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

__all__ = ["Excited"]


class Excited:
    """Wraps an axis controller (`step(error_m, feedforward_v) -> (u_v, saturated)`)."""

    def __init__(self, law: Any, excitation_v: Iterable[float]) -> None:
        self.law = law
        self._x = [float(v) for v in excitation_v]
        self._k = 0

    def step(self, error_m: float, feedforward_v: float = 0.0) -> tuple[float, bool]:
        k = self._k
        self._k = k + 1
        x = self._x[k] if k < len(self._x) else 0.0
        return self.law.step(error_m, feedforward_v + x)

    def reset(self) -> None:
        self.law.reset()
        self._k = 0
