"""Discrete PID with filtered derivative, output clamp, anti-windup and feedforward.

Continuous law (parallel form): u = kp e + ki/s e + kd N s/(s + N) e + ff.
Discretisation at period T (s):
- integral, backward Euler: i_k = i_{k-1} + ki T e_k;
- derivative, backward Euler of the first-order filter:
  d_k = (d_{k-1} + kd N (e_k - e_{k-1})) / (1 + N T);
- u_k = clamp(kp e_k + i_k + d_k + ff_k, +-limit).
Anti-windup (on by default, as LinuxCNC and ros2_controllers do): conditional integration:
while the output is clamped, the integral is not moved further in the clamped direction.

Units: error in m, output in V, so kp is V/m, ki V/(m s), kd V s/m, N rad/s. Files give
gains with an explicit unit (`gain_unit: V/mm`) that `PidGains.from_unit` converts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mill_common.lti import Block, ModalSystem

__all__ = ["PidGains", "PidController", "pid_system", "GAIN_UNITS"]

# gain unit -> factor from "V per <unit>" to V/m
GAIN_UNITS = {"V/m": 1.0, "V/mm": 1e3, "V/um": 1e6}


@dataclass(frozen=True)
class PidGains:
    kp: float  # V/m
    ki: float  # V/(m s)
    kd: float  # V s/m
    n: float  # derivative filter, rad/s

    @classmethod
    def from_unit(cls, kp: float, ki: float, kd: float, n: float, unit: str) -> PidGains:
        """Gains given in V per `unit` of error (V/m, V/mm or V/um), returned in V/m."""
        try:
            f = GAIN_UNITS[unit]
        except KeyError:
            known = ", ".join(GAIN_UNITS)
            raise ValueError(f"unknown gain unit {unit!r} (one of: {known})") from None
        return cls(kp * f, ki * f, kd * f, n)


class PidController:
    """One PID channel stepped once per tick with Python floats."""

    __slots__ = ("kp", "_ki_t", "_kd_n", "_alpha", "limit", "anti_windup",
                 "_i", "_d", "_e_prev")

    def __init__(self, gains: PidGains, rate_hz: float, limit_v: float = float("inf"),
                 anti_windup: bool = True) -> None:
        if not rate_hz > 0:
            raise ValueError(f"rate must be > 0 Hz, got {rate_hz}")
        t = 1.0 / rate_hz
        self.kp = gains.kp
        self._ki_t = gains.ki * t
        self._alpha = 1.0 / (1.0 + gains.n * t)
        self._kd_n = gains.kd * gains.n
        self.limit = limit_v
        self.anti_windup = anti_windup
        self.reset()

    def reset(self) -> None:
        self._i = 0.0
        self._d = 0.0
        self._e_prev = 0.0

    def step(self, error: float, feedforward: float = 0.0) -> tuple[float, bool]:
        """u_k for error e_k (m) and feedforward (V); returns (clamped u in V, saturated)."""
        i_new = self._i + self._ki_t * error
        d = self._alpha * (self._d + self._kd_n * (error - self._e_prev))
        raw = self.kp * error + i_new + d + feedforward
        lim = self.limit
        u = -lim if raw < -lim else (lim if raw > lim else raw)
        saturated = u != raw
        if saturated and self.anti_windup and (raw - u) * error > 0.0:
            i_new = self._i  # do not integrate further into the limit
            raw = self.kp * error + i_new + d + feedforward
            u = -lim if raw < -lim else (lim if raw > lim else raw)
        self._i = i_new
        self._d = d
        self._e_prev = error
        return u, saturated


def pid_system(gains: PidGains, dt: float) -> ModalSystem:
    """The unclamped discrete PID above as a ModalSystem (for the stability gate).

    ki T z/(z-1) + kd N/(1+NT) (z-1)/(z-a), a = 1/(1+NT): feedthrough kp + ki T + kd N a,
    a pole at z = 1 with residue ki T, a pole at z = a with residue kd N a (a - 1).
    """
    a = 1.0 / (1.0 + gains.n * dt)
    ki_t = gains.ki * dt
    kd_n = gains.kd * gains.n * a
    blocks = []
    for pole, residue in ((1.0, ki_t), (a, kd_n * (a - 1.0))):
        if residue != 0.0:
            g = abs(residue) ** 0.5
            blocks.append(Block(np.array([[pole]]), np.array([g]), np.array([residue / g])))
    return ModalSystem(tuple(blocks), gains.kp + ki_t + kd_n, dt)
