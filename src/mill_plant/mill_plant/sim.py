"""The simulated machine: three axis plants, disturbance, encoder quantisation.

Per tick k: `measure(k)` gives the true output y_k (before disturbance), the disturbance
d_k and the encoder reading q(y_k + d_k); `apply(u_k)` holds the (clamped) commands over
[t_k, t_k+1) and advances the plant states to k+1 (exact ZOH). With `delay_ticks=1` the
plant applies u_{k-1} instead (u_-1 = 0), as a real-time loop with one sample of delay.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from mill_common.contract import AXES
from mill_common.machine import AxisModel, Friction, MachineModel
from mill_plant.cutting import InputLoad
from mill_plant.disturbance import DisturbanceTable

__all__ = ["AxisPlant", "MachineSim", "Measurement", "quantize"]


def quantize(y_m: float, resolution_m: float) -> float:
    """Encoder reading: the nearest count (round half up), in metres; 0 = no quantisation."""
    if resolution_m <= 0.0:
        return y_m
    return math.floor(y_m / resolution_m + 0.5) * resolution_m


def clamp(u: float, limit: float) -> float:
    """u limited to [-limit, limit]."""
    return -limit if u < -limit else (limit if u > limit else u)


class AxisPlant:
    """One axis: discrete ZOH model stepped with Python floats (V in, m out)."""

    def __init__(self, model: AxisModel, rate_hz: float) -> None:
        self.model = model
        self.system = model.discrete(rate_hz)
        self._stepper = self.system.stepper()
        self._update = self._stepper.update
        self.limit = model.command_limit_v
        self.friction = model.friction
        self._rate = rate_hz
        self._y_prev = 0.0

    def output(self) -> float:
        """True position y_k (m); the ZOH model of a strictly proper plant has no feedthrough."""
        return self._stepper.output(0.0)

    def apply(self, u_v: float, load_v: float = 0.0) -> float:
        """Hold u over one period (clamped to the command limit), plus a load [V] that acts
        at the plant input beyond the amplifier (cutting forces); returns the plant's input."""
        lim = self.limit  # clamp(u_v, lim), inline: every axis, every tick
        u = -lim if u_v < -lim else (lim if u_v > lim else u_v)
        if load_v:
            u += load_v
        if self.friction is not None:
            u = self._with_friction(u, self.friction)
        self._update(u)
        return u

    def _with_friction(self, u: float, f: Friction) -> float:
        """The command after stick-slip friction (velocity from the last two outputs)."""
        y = self._stepper.output(0.0)
        v = (y - self._y_prev) * self._rate
        self._y_prev = y
        if abs(v) < f.stuck_velocity_m_s:
            if abs(u) <= f.static_v:
                return 0.0
            return u - math.copysign(f.coulomb_v, u)
        return u - math.copysign(f.coulomb_v, v)

    def reset(self) -> None:
        self._stepper.reset()
        self._y_prev = 0.0

    def come_to_rest(self) -> None:
        """Stand the axis still where it is (what a holding brake does to its momentum):
        the state becomes x = (I - A)^-1 B u, with u the constant input that holds the
        present output y there (least squares where the plant has a pole at z = 1)."""
        y = self.output()
        a, b, c, _ = self.system.to_ss()
        n = a.shape[0]
        m = np.zeros((n + 1, n + 1))
        m[:n, :n] = np.eye(n) - a
        m[:n, n] = -b[:, 0]
        m[n, :n] = c[0]
        rhs = np.zeros(n + 1)
        rhs[n] = y
        sol = np.linalg.lstsq(m, rhs, rcond=None)[0]
        self._stepper._x[:] = [float(v) for v in sol[:n]]
        self._y_prev = self.output()


class Measurement(NamedTuple):  # a tuple: made every tick, cheaply
    true: tuple[float, float, float]  # plant output, m
    disturbance: tuple[float, float, float]  # m
    measured: tuple[float, float, float]  # encoder reading of true + disturbance, m


class MachineSim:
    """The three axes with disturbance and encoders, advanced one tick at a time."""

    def __init__(self, model: MachineModel, rate_hz: float, disturbance: DisturbanceTable,
                 delay_ticks: int = 0, load: InputLoad | None = None) -> None:
        if delay_ticks not in (0, 1):
            raise ValueError("delay_ticks must be 0 or 1")
        self.axes = [AxisPlant(model.axes[a], rate_hz) for a in AXES]
        self.disturbance = disturbance
        self.delay_ticks = delay_ticks
        self._held = (0.0, 0.0, 0.0)
        self._res = [model.axes[a].encoder_resolution_m for a in AXES]
        self._outputs = [p._stepper.output for p in self.axes]  # AxisPlant.output, unwrapped
        self.load = load  # volts at the plant input per tick (cutting), None = none
        self._k = 0

    def measure(self, k: int) -> Measurement:
        self._k = k
        ox, oy, oz = self._outputs  # unrolled and `quantize` inline: this runs every tick
        true = (ox(0.0), oy(0.0), oz(0.0))
        d = self.disturbance.at(k)
        rx, ry, rz = self._res
        floor = math.floor
        mx, my, mz = true[0] + d[0], true[1] + d[1], true[2] + d[2]
        meas = (floor(mx / rx + 0.5) * rx if rx > 0.0 else mx,
                floor(my / ry + 0.5) * ry if ry > 0.0 else my,
                floor(mz / rz + 0.5) * rz if rz > 0.0 else mz)
        return Measurement(true, d, meas)

    def come_to_rest(self) -> None:
        """Every axis stood still where it is (`AxisPlant.come_to_rest`), and a delayed
        command dropped."""
        for p in self.axes:
            p.come_to_rest()
        self._held = (0.0, 0.0, 0.0)

    def apply(self, commands: tuple[float, float, float]) -> tuple[float, float, float]:
        """Apply this tick's commands (or the previous tick's, with one tick of delay)."""
        if self.delay_ticks:
            held = self._held
            self._held = (commands[0], commands[1], commands[2])
            commands = held
        if self.load is not None:
            load = self.load.at(self._k)
            return tuple(p.apply(u, f) for p, u, f in  # type: ignore[return-value]
                         zip(self.axes, commands, load))
        px, py, pz = self.axes
        return (px.apply(commands[0]), py.apply(commands[1]), pz.apply(commands[2]))
