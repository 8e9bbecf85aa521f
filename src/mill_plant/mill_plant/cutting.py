"""The cutting load of a slot milled along the setpoint: mechanistic forces at the plant input.

Scenario entry `disturbance: [{type: cutting, ...}]` (SI after load):

- Tooth passing: the spindle turns at S rpm (the program's S with M3/M4, or `spindle_rpm`);
  with z flutes a tooth enters the cut every 60 / (z S) s (35 krpm, 2 flutes: 1167 Hz).
- Slotting (full immersion: the tool cuts its groove): a tooth is engaged for tooth angles
  phi in [0, pi]. The feed per tooth is f_t = feed / (z S / 60), the feed being the setpoint's
  speed across the spindle axis; the axial depth a is how far the setpoint is below the work
  surface (`surface_mm`, along the spindle axis).
- Chips and ploughing (micro-milling at these feeds: f_t = 0.057 um at 4 mm/min is far below
  the minimum chip thickness of a tool with a 1-2 um edge radius): a tooth whose uncut
  thickness stays below `min_chip_um` forms no chip; the material it leaves is cut by a later
  tooth, when the feed accumulated since the last chip passes the next multiple of the minimum
  (intermittent chip formation: on average one chip every h_min / f_t passes, 8.75 at
  4 mm/min). A chip-forming tooth loads the tool with the mechanistic forces F_t = K_t a h,
  F_r = K_r a h, h = H sin(phi), H the thickness accumulated since the last chip; a ploughing
  tooth (no chip) rubs the wall with a radial edge force F_r = K_p a.
- Forces on the tool in the feed frame (x: feed, y: spindle axis x feed; Altintas' slotting
  convention, M3 clockwise seen from the spindle; M4 mirrors y):
  F_x = -F_t cos(phi) - F_r sin(phi), F_y = F_t sin(phi) - F_r cos(phi).
- They enter the plant input of each axis through `force_to_volts_v_per_n` (V per N: the
  drive's force constant, not identified in the source; default 0.1 V/N, a 10 N/V drive:
  a 1 A/V current amplifier on a 10 N/A linear motor or its screw-driven equivalent).

The load is computed at the control rate from the setpoint of each tick (commanded feed and
depth: an open-loop load, no regenerative chatter), a pure function of the trajectory; the
tooth-passing frequency (1167 Hz) lies above the 500 Hz Nyquist rate of a 1 kHz loop, so
the per-tick samples alias it (to 167 Hz), as a 1 kHz data acquisition would.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mill_common.config import ConfigError, Section
from mill_common.contract import AXES

__all__ = ["Cutting", "parse_cutting", "cutting_volts", "InputLoad", "input_load"]

_MIN_FEED_M_S = 1e-12  # below this speed across the spindle axis the tool is not feeding


@dataclass(frozen=True)
class Cutting:
    """A cutting load (SI: N/m^2, N/m, m, V/N); spindle_rpm None: the program's S."""

    flutes: int
    kt_n_m2: float
    kr_n_m2: float
    ploughing_n_m: float
    min_chip_m: float
    force_to_volts_v_per_n: float
    spindle_axis: str
    surface_m: float
    spindle_rpm: float | None
    axes: tuple[str, ...] = AXES

    def tooth_rate_hz(self, rpm: float) -> float:
        return self.flutes * abs(rpm) / 60.0


def parse_cutting(sec: Section) -> Cutting:
    """The keys of a `type: cutting` entry (the caller has read `type`)."""
    flutes = sec.integer("flutes", 2, min=1)
    kt = sec.number("kt_n_mm2", 1500.0, min=0.0) * 1e6
    kr = sec.number("kr_n_mm2", 600.0, min=0.0) * 1e6
    kp = sec.number("ploughing_n_mm", 2.0, min=0.0) * 1e3
    h_min = sec.quantity("min_chip", "length", default=0.5e-6)
    if h_min <= 0:
        raise ConfigError(f"{sec.where}.min_chip: must be > 0")
    factor = sec.number("force_to_volts_v_per_n", 0.1, min=0.0)
    axis = sec.string("spindle_axis", "x", choices=AXES)
    surface = sec.quantity("surface", "length", default=0.0)
    rpm = sec.optional_number("spindle_rpm", min=0.0)
    return Cutting(flutes, kt, kr, kp, h_min, factor, axis, surface, rpm)


def cutting_volts(term: Cutting, rate_hz: float, position: np.ndarray, velocity: np.ndarray,
                  spindle_rpm: float) -> np.ndarray:
    """The load [V] per tick and axis, (N, 3), of setpoints position [m] and velocity [m/s]
    (N, 3) at ticks 0..N-1; spindle_rpm signed (M3 > 0, M4 < 0; 0: no cutting)."""
    n = len(position)
    out = np.zeros((n, 3))
    rpm = term.spindle_rpm if term.spindle_rpm is not None else spindle_rpm
    if n == 0 or rpm == 0.0 or term.force_to_volts_v_per_n == 0.0:
        return out
    axis = np.zeros(3)
    axis[AXES.index(term.spindle_axis)] = 1.0
    depth = np.maximum(term.surface_m - position @ axis, 0.0)
    across = velocity - np.outer(velocity @ axis, axis)
    feed = np.linalg.norm(across, axis=1)
    feeding = (feed > _MIN_FEED_M_S) & (depth > 0.0)
    if not np.any(feeding):
        return out
    fx = np.zeros((n, 3))
    fx[feeding] = across[feeding] / feed[feeding, None]
    fy = np.cross(axis, fx) * math.copysign(1.0, rpm)
    z = term.flutes
    tooth_hz = term.tooth_rate_hz(rpm)
    t = np.arange(n) / rate_hz
    fed = np.concatenate([[0.0], np.cumsum(feed)[:-1]]) / rate_hz  # feed distance at t_k [m]
    # every tooth pass up to the end: the fed distance when it enters, whether it forms a chip
    passes = int(math.floor(t[-1] * tooth_hz)) + 1
    t_pass = np.arange(passes) / tooth_hz
    fed_pass = np.interp(t_pass, t, fed)
    level = np.floor(fed_pass / term.min_chip_m)
    chip = np.concatenate([[False], np.diff(level) > 0])
    last_chip = np.maximum.accumulate(np.where(chip, np.arange(passes), 0))
    prev = np.concatenate([[0], last_chip[:-1]])
    thickness = np.where(chip, fed_pass - fed_pass[prev], 0.0)
    theta = 2.0 * math.pi * tooth_hz * t / z  # spindle angle [rad]
    q_now = np.floor(tooth_hz * t).astype(int)
    f_total = np.zeros((n, 3))
    for m in range(math.ceil(z / 2) + 1):
        q = q_now - m
        phi = theta - 2.0 * math.pi * q / z
        engaged = feeding & (q >= 0) & (phi < math.pi)
        qi = np.clip(q, 0, passes - 1)
        h = thickness[qi] * np.sin(phi)
        cuts = chip[qi]
        ft = np.where(cuts, term.kt_n_m2 * depth * h, 0.0)
        fr = np.where(cuts, term.kr_n_m2 * depth * h, term.ploughing_n_m * depth)
        ft, fr = np.where(engaged, ft, 0.0), np.where(engaged, fr, 0.0)
        c, s = np.cos(phi), np.sin(phi)
        f_total += (-ft * c - fr * s)[:, None] * fx + (ft * s - fr * c)[:, None] * fy
    mask = np.array([a in term.axes for a in AXES], dtype=float)
    return term.force_to_volts_v_per_n * f_total * mask


def input_load(terms: list, rate_hz: float, position: np.ndarray, velocity: np.ndarray,
               spindle_rpm: float) -> InputLoad | None:
    """The summed load of the `Cutting` terms among `terms` (None if there are none)."""
    cuts = [t for t in terms if isinstance(t, Cutting)]
    if not cuts:
        return None
    total = np.zeros((len(position), 3))
    for t in cuts:
        total += cutting_volts(t, rate_hz, position, velocity, spindle_rpm)
    return InputLoad(total)


class InputLoad:
    """Per-tick volts added at the plant input after the command clamp (zero beyond)."""

    def __init__(self, volts: np.ndarray) -> None:
        self.array = np.asarray(volts, dtype=float).reshape(-1, 3)
        self._rows: list[tuple[float, float, float]] = [
            (float(r[0]), float(r[1]), float(r[2])) for r in self.array]
        self._zero = (0.0, 0.0, 0.0)

    def at(self, k: int) -> tuple[float, float, float]:
        return self._rows[k] if 0 <= k < len(self._rows) else self._zero
