"""Contour error (tangent-line method) and the cross-coupling controller.

The tracking error is e = r - y (reference minus measured, m). The contour error is its
component normal to the path: the vector from the measured position to the tangent line
through the reference point, eps = e - (e . t) t, with t the unit path tangent of the
setpoint. The cross-coupling (CC) controller applies one PID law to each component of eps
and its outputs (V) are added to the axis commands: the correction is distributed to the
axes along the contour-error direction, as in Koren's cross-coupled control.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

from mill_control.pid import PidController, PidGains

__all__ = ["ContourSample", "contour_error", "CrossCoupling"]

Vec3 = tuple[float, float, float]


class ContourSample(NamedTuple):  # a tuple: made every tick, cheaply
    tracking: Vec3  # r - y, m
    contour: Vec3  # normal component of the tracking error, m
    magnitude: float  # |contour|, m


def contour_error(reference: Sequence[float], measured: Sequence[float],
                  tangent: Sequence[float]) -> ContourSample:
    """Tracking and contour error of one sample (tangent-line estimate)."""
    ex = reference[0] - measured[0]
    ey = reference[1] - measured[1]
    ez = reference[2] - measured[2]
    tx, ty, tz = tangent[0], tangent[1], tangent[2]
    along = ex * tx + ey * ty + ez * tz
    cx = ex - along * tx
    cy = ey - along * ty
    cz = ez - along * tz
    return ContourSample((ex, ey, ez), (cx, cy, cz), (cx * cx + cy * cy + cz * cz) ** 0.5)


class CrossCoupling:
    """The CC controller: one PID per contour-error component, outputs in V."""

    def __init__(self, gains: PidGains, rate_hz: float, limit_v: float) -> None:
        self._pids = [PidController(gains, rate_hz, limit_v) for _ in range(3)]

    def reset(self) -> None:
        for p in self._pids:
            p.reset()

    def step(self, contour: Sequence[float]) -> Vec3:
        """The correction c_k (V per axis) for the contour error eps_k (m)."""
        p0, p1, p2 = self._pids
        return (p0.step(contour[0])[0], p1.step(contour[1])[0], p2.step(contour[2])[0])
