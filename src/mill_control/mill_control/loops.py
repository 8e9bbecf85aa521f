"""The contour node's per-tick role, without ROS (the axis nodes' is `axis_law.AxisLaw`).

`ContourLoop`: the tracking and contour error of tick k and, cross-coupled, the correction
c_k (V per axis, or m for the internal-model CC). The offline loop (`closed_loop`) steps the
same object the `contour_error` node calls, as it steps each axis's `AxisLaw` that the
`hinf_axis`/`pid_axis` nodes call: the sign of the error, the tick order and the
construction live in the cores once.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from mill_common.machine import MachineModel
from mill_control.contour import ContourSample, contour_error
from mill_control.specs import ControllerSpec, build_cross_coupling

__all__ = ["ContourLoop"]

Vec3 = tuple[float, float, float]


class ContourLoop:
    """Contour error of each tick and, when `cc` is given, the cross-coupling correction."""

    def __init__(self, cc: Any = None) -> None:
        self.cc = cc  # CrossCoupling, ReferenceCrossCoupling or None

    @classmethod
    def from_spec(cls, spec: ControllerSpec, rate_hz: float, limit_v: float,
                  machine: MachineModel | None = None) -> ContourLoop:
        """The contour role of a scenario's controller spec (as the offline loop runs)."""
        return cls(build_cross_coupling(spec, rate_hz, limit_v, machine))

    @property
    def cross_coupled(self) -> bool:
        return self.cc is not None

    def step(self, reference: Sequence[float], measured: Sequence[float],
             tangent: Sequence[float]) -> tuple[ContourSample, Vec3 | None]:
        """(tracking and contour error, correction per axis or None) of one tick."""
        ce = contour_error(reference, measured, tangent)
        return ce, (self.cc.step(ce.contour) if self.cc is not None else None)
