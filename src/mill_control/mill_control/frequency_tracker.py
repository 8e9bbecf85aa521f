"""Online estimate of a disturbance frequency the controller is not told (adaptive notch).

The disturbance is seen through a disturbance observer: d_k = y_k - yhat_k, the measured
position minus the nominal axis model (exact ZOH) driven by the applied, clamped command.
It holds the disturbance (and the model's error) but not the path, and it does not vanish
when the internal model cancels the disturbance on the measurement, so the estimate keeps
its information in closed loop.

The estimator is the constrained second-order adaptive notch filter (Nehorai 1985; the
normalised gradient form of Regalia): with a = 2 cos(omega T),
    x_k = d_k + rho a x_{k-1} - rho^2 x_{k-2},   eps_k = x_k - a x_{k-1} + x_{k-2},
    a <- a + mu eps_k x_{k-1} / p_k,   p_k = lambda p_{k-1} + (1 - lambda) x_{k-1}^2,
a clamped to the band [f_min, f_max]. omega = acos(a / 2) / T (rad/s).
"""

from __future__ import annotations

import math

from mill_common.lti import ModalSystem

__all__ = ["FrequencyTracker"]


class FrequencyTracker:
    """Tracks the dominant frequency (rad/s) of y - G_model(u_applied) in a band."""

    __slots__ = ("model", "_model", "_a", "_lo", "_hi", "_x1", "_x2", "_p", "rho", "mu", "lam",
                 "dt", "_pending")

    def __init__(self, model_d: ModalSystem, initial_rad_s: float, band_rad_s: tuple[float, float],
                 rho: float = 0.98, mu: float = 0.002, lam: float = 0.995) -> None:
        if model_d.dt is None:
            raise ValueError("frequency tracker: the model must be discrete")
        self.dt = float(model_d.dt)
        lo, hi = band_rad_s
        if not (0 < lo <= initial_rad_s <= hi < math.pi / self.dt):
            raise ValueError(f"frequency tracker: need 0 < f_min <= initial <= f_max < Nyquist, "
                             f"got {lo:g} <= {initial_rad_s:g} <= {hi:g} rad/s")
        self.model = model_d  # the nominal axis model (the batch loop steps it as an array)
        self._model = model_d.stepper()
        self._a = 2.0 * math.cos(initial_rad_s * self.dt)
        self._hi = 2.0 * math.cos(lo * self.dt)  # a falls as the frequency rises
        self._lo = 2.0 * math.cos(hi * self.dt)
        self._x1 = self._x2 = 0.0
        self._p = 0.0
        self.rho, self.mu, self.lam = rho, mu, lam
        self._pending = 0.0

    @property
    def frequency_rad_s(self) -> float:
        return math.acos(0.5 * self._a) / self.dt

    def update(self, measured_m: float) -> float:
        """Feed y_k (before this tick's command); returns the current estimate (rad/s)."""
        d = measured_m - self._model.output(0.0)
        a, rho = self._a, self.rho
        x = d + rho * a * self._x1 - rho * rho * self._x2
        eps = x - a * self._x1 + self._x2
        self._p = self.lam * self._p + (1.0 - self.lam) * self._x1 * self._x1
        if self._p > 0.0:
            a += self.mu * eps * self._x1 / self._p
            a = self._lo if a < self._lo else (self._hi if a > self._hi else a)
            self._a = a
        self._x2, self._x1 = self._x1, x
        return math.acos(0.5 * self._a) / self.dt

    def applied(self, u_v: float) -> None:
        """The command applied this tick (clamped, V): advances the model."""
        self._model.update(u_v)
