"""A helix as a Curve: evaluated and measured exactly, in memory independent of its turns.

p(tau) = c + R (cos(tau) e1 + sin(tau) e2) + h tau n, tau in [0, T] (T = |sweep| [rad],
h = rise / T [m/rad]; e2 carries the sweep's sign), parametrised by arc length
s = tau sqrt(R^2 + h^2). A G-code helix of a million turns is one object of a few hundred
bytes (a polyline of its chords would take gigabytes).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from .paths import Curve, _dot, _points, _vec3

__all__ = ["Helix"]

_PERIODS = 2  # periods searched on either side of the point's height (the proof needs 1)
_SUBINTERVALS = 4  # per period, each refined from its best sample
_SAMPLES = 6  # per subinterval
_NEWTON_STEPS = 8


class Helix(Curve):
    """Helix from `start` around the axis through `center` along the unit `normal`,
    turning `sweep_rad` (signed, right-hand rule about `normal`) while rising `rise` [m]
    along it."""

    def __init__(self, center: ArrayLike, start: ArrayLike, normal: ArrayLike,
                 sweep_rad: float, rise: float) -> None:
        n = _vec3(normal, "helix: normal")
        n = n / float(np.linalg.norm(n))
        start_v = _vec3(start, "helix: start")
        radial = start_v - _vec3(center, "helix: center")
        radial = radial - (radial @ n) * n
        self.radius = float(np.linalg.norm(radial))
        if not self.radius > 0.0 or not math.isfinite(sweep_rad) or sweep_rad == 0.0:
            raise ValueError("helix: needs a radius > 0 and a non-zero sweep")
        self.c = start_v - radial  # on the axis, at the start's height
        self.n = n
        self.e1 = radial / self.radius
        sign = 1.0 if sweep_rad > 0 else -1.0
        self.e2 = sign * np.cross(n, self.e1)
        self.turn = abs(float(sweep_rad))  # T [rad]
        self.pitch = float(rise) / self.turn  # h [m/rad]
        self.speed = math.hypot(self.radius, self.pitch)  # ds/dtau [m/rad]
        self.length = self.speed * self.turn
        self.start = start_v
        self.end = self._at(np.array([self.turn]))[0]

    def _at(self, tau: np.ndarray) -> np.ndarray:
        return (self.c + self.radius * (np.cos(tau)[:, None] * self.e1
                                        + np.sin(tau)[:, None] * self.e2)
                + (self.pitch * tau)[:, None] * self.n)

    def evaluate(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        tau = self._s(s) / self.speed
        c, sn = np.cos(tau)[:, None], np.sin(tau)[:, None]
        p = self._at(tau)
        dp = (self.radius * (-sn * self.e1 + c * self.e2) + self.pitch * self.n) / self.speed
        ddp = -self.radius * (c * self.e1 + sn * self.e2) / self.speed**2
        return p, dp, ddp

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Exact distance [m] of each point to the helix.

        With the point at (rho, phi, z) about the axis, the squared distance is
        f(tau) = rho^2 + R^2 - 2 rho R cos(tau - phi) + (z - h tau)^2. Its minimum lies
        within one period of the turn nearest the point's height tau_z = z / h (a period
        further away is farther by at least (2 pi h)^2 along the axis than that turn's
        nearest point), so only the periods around tau_z are searched: sampled, each
        quarter period's best sample refined by safeguarded Newton steps, the ends
        included; the distance is then taken between the points themselves."""
        q = _points(points)
        w = q - self.c
        x, y, z = _dot(w, self.e1), _dot(w, self.e2), _dot(w, self.n)
        rho, phi = np.hypot(x, y), np.arctan2(y, x)
        rr, h, big_t = rho * self.radius, self.pitch, self.turn

        def f(tau: np.ndarray) -> np.ndarray:
            return (-2.0 * rr[:, None] * np.cos(tau - phi[:, None])
                    + (z[:, None] - h * tau) ** 2)

        with np.errstate(divide="ignore", invalid="ignore"):
            tz = np.clip(np.where(h != 0.0, z / h, 0.0), 0.0, big_t)
        k0 = np.round((tz - phi) / (2.0 * math.pi))
        width = 2.0 * math.pi / _SUBINTERVALS
        n_sub = (2 * _PERIODS + 1) * _SUBINTERVALS
        # subinterval j of the window: [lo_j, lo_j + width] around the periods k0 +- _PERIODS
        lo = (phi + 2.0 * math.pi * (k0 - _PERIODS) - math.pi)[:, None] + width * np.arange(n_sub)
        frac = np.linspace(0.0, 1.0, _SAMPLES)
        tau = np.clip(lo[:, :, None] + width * frac, 0.0, big_t)  # (N, n_sub, samples)
        vals = f(tau.reshape(len(q), -1)).reshape(tau.shape)
        best = np.take_along_axis(tau, vals.argmin(axis=2)[:, :, None], axis=2)[:, :, 0]
        a = np.clip(lo - width / _SAMPLES, 0.0, big_t)
        b = np.clip(lo + width * (1.0 + 1.0 / _SAMPLES), 0.0, big_t)
        fb = f(best)
        for _ in range(_NEWTON_STEPS):
            d = best - phi[:, None]
            g = 2.0 * rr[:, None] * np.sin(d) - 2.0 * h * (z[:, None] - h * best)
            curv = 2.0 * rr[:, None] * np.cos(d) + 2.0 * h * h
            with np.errstate(divide="ignore", invalid="ignore"):
                step = np.where(curv > 0.0, g / curv, np.sign(g) * width / _SAMPLES)
            trial = np.clip(best - step, a, b)
            ft = f(trial)
            better = ft < fb
            best, fb = np.where(better, trial, best), np.where(better, ft, fb)
        cand = np.concatenate([best, np.zeros((len(q), 1)), np.full((len(q), 1), big_t)],
                              axis=1)
        tau_min = np.take_along_axis(cand, f(cand).argmin(axis=1)[:, None], axis=1)[:, 0]
        return np.linalg.norm(q - self._at(tau_min), axis=1)

    def box(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper corner [m] of a box that holds the helix (its circle's box swept
        along the rise)."""
        half = self.radius * np.sqrt(np.clip(1.0 - self.n**2, 0.0, 1.0))
        ends = np.stack([self.c, self.c + self.pitch * self.turn * self.n])
        return ends.min(axis=0) - half, ends.max(axis=0) + half

    def __repr__(self) -> str:
        return (f"Helix(radius={self.radius}, turns={self.turn / (2 * math.pi):g}, "
                f"rise={self.pitch * self.turn})")
