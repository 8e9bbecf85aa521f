"""The trajectory's per-tick role, without ROS: the setpoint of tick k, held after a fault.

`SetpointSource` is what the `trajectory` node answers to each measurement and what the
offline loop asks each tick. A fault latched in tick k stops the motion: every later tick
gets the position and tangent of tick k at rest (zero velocity and acceleration). A fault
that arrives after later ticks were already answered holds at the newest one answered.
"""

from __future__ import annotations

from typing import Protocol

__all__ = ["SetpointSource", "Setpoint"]

Vec3 = tuple[float, float, float]
# (position m, velocity m/s, acceleration m/s^2, unit tangent), as TrajectoryTable gives
Setpoint = tuple[Vec3, ...]
ZERO3: Vec3 = (0.0, 0.0, 0.0)


class SetpointTable(Protocol):
    def setpoint(self, k: int) -> Setpoint: ...


class SetpointSource:
    """Setpoints of a sampled trajectory (`table.setpoint(k)`), held at rest after a fault."""

    def __init__(self, table: SetpointTable) -> None:
        self.table = table
        self.held: Setpoint | None = None  # the setpoint every tick gets once stopped
        self.held_from = -1  # the tick whose position is held
        self._last = -1  # the newest tick answered

    def setpoint(self, k: int) -> Setpoint:
        """The setpoint of tick k (k < 0 reads as 0)."""
        k = max(k, 0)
        if k > self._last:
            self._last = k
        if self.held is not None and k > self.held_from:
            return self.held
        return self.table.setpoint(k)

    def stop(self, k: int) -> bool:
        """A fault latched in tick k: hold from the next tick on (at the newest answered one
        if that is later). Returns True when this stops the motion (the first fault)."""
        if self.held is not None:
            return False
        k = max(k, self._last, 0)
        pos, _, _, tan = self.table.setpoint(k)
        self.held, self.held_from = (pos, ZERO3, ZERO3, tan), k
        return True

    @property
    def stopped(self) -> bool:
        return self.held is not None
