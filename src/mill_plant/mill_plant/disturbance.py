"""Position disturbances added at the plant output (metres).

A disturbance is a sum of terms (sinusoid, step, ramp (drift), seeded band-limited noise:
measurement noise), each on a set
of axes. Its value at tick k is a pure function of (seed, axis, k): noise is a sum of
sinusoids whose frequencies and phases come from a generator seeded with (seed, axis, term),
so any process that evaluates it gets the same bits, whatever the run's length and however
the ticks are grouped into chunks (a plant of N ticks and a DAQ emulator that runs for as
long as a driver holds it agree on every tick they share).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from mill_common.config import ConfigError, Section, parse_yaml
from mill_common.contract import AXES
from mill_plant.cutting import Cutting, parse_cutting

__all__ = ["Sinusoid", "Step", "Ramp", "Noise", "DisturbanceTable", "parse_disturbances",
           "parse_disturbance_text", "check_rate", "CHUNK_TICKS", "REALTIME_CHUNK_TICKS"]

_NOISE_COMPONENTS = 64
CHUNK_TICKS = 1 << 15  # ticks per chunk evaluated at once: the quickest per tick (offline)
# Ticks per chunk of a loop that runs in real time (the DAQ emulator's, the manager's): about
# 0.1 ms of work per 16 ticks with noise, where a whole-run chunk of 32768 ticks (the offline
# loop's, quickest per tick) takes 0.4 s at once.
REALTIME_CHUNK_TICKS = 16


@dataclass(frozen=True)
class Sinusoid:
    amplitude_m: float
    frequency_rad_s: float
    phase_rad: float
    axes: tuple[str, ...]

    def values(self, t: np.ndarray, seed: int, axis: int, term: int) -> np.ndarray:
        return self.amplitude_m * np.sin(self.frequency_rad_s * t + self.phase_rad)


@dataclass(frozen=True)
class Step:
    amplitude_m: float
    time_s: float
    axes: tuple[str, ...]

    def values(self, t: np.ndarray, seed: int, axis: int, term: int) -> np.ndarray:
        return np.where(t >= self.time_s, self.amplitude_m, 0.0)


@dataclass(frozen=True)
class Ramp:
    """Drift: a position offset growing at `rate_m_s` from `time_s` on."""

    rate_m_s: float
    time_s: float
    axes: tuple[str, ...]

    def values(self, t: np.ndarray, seed: int, axis: int, term: int) -> np.ndarray:
        return np.where(t >= self.time_s, self.rate_m_s * (t - self.time_s), 0.0)


@dataclass(frozen=True)
class Noise:
    """Band-limited noise: equal-power sinusoids uniform in (0, bandwidth], given RMS."""

    rms_m: float
    bandwidth_hz: float
    axes: tuple[str, ...]

    def values(self, t: np.ndarray, seed: int, axis: int, term: int) -> np.ndarray:
        f, ph = _noise_components(self.bandwidth_hz, seed, axis, term)
        amp = self.rms_m * math.sqrt(2.0 / _NOISE_COMPONENTS)
        return amp * np.sin(2 * math.pi * f[None, :] * t[:, None] + ph[None, :]).sum(axis=1)


@functools.lru_cache(maxsize=256)
def _noise_components(bandwidth_hz: float, seed: int, axis: int, term: int
                      ) -> tuple[np.ndarray, np.ndarray]:
    """The noise's frequencies (Hz) and phases (rad), drawn once per (seed, axis, term):
    a chunk of a few ticks then costs its sines, not a new generator."""
    rng = np.random.default_rng([seed, axis, term])
    f = rng.uniform(0.0, bandwidth_hz, _NOISE_COMPONENTS)
    ph = rng.uniform(0.0, 2 * math.pi, _NOISE_COMPONENTS)
    f.flags.writeable = ph.flags.writeable = False
    return f, ph


Term = Sinusoid | Step | Ramp | Noise | Cutting  # Cutting: at the plant input (cutting.py)


class DisturbanceTable:
    """Per-tick disturbance values for ticks 0..n-1 (metres), zero beyond; `n_ticks` None:
    every tick k >= 0, without end (a machine that runs as long as it is driven).

    Evaluated lazily in chunks of `chunk_ticks` (the noise's 64 components per tick would
    otherwise take 1.5 kB per tick of a run): `at(k)` holds one chunk at a time, so memory is
    bounded whatever the run's length; every value is the same float as a whole-run table's
    and as any other chunking's (each tick's sum is formed the same way, element by element;
    tests/mill_plant/test_disturbance.py checks it). A small chunk spreads the work over the
    ticks (the DAQ emulator's: no stall of a real-time exchange at a chunk boundary)."""

    def __init__(self, terms: list[Term], rate_hz: float, n_ticks: int | None, seed: int,
                 chunk_ticks: int = CHUNK_TICKS) -> None:
        self.terms = list(terms)
        check_rate(self.terms, rate_hz)
        self.rate_hz, self.n_ticks, self.seed = rate_hz, n_ticks, seed
        self.chunk_ticks = max(1, chunk_ticks)
        self._start = -1  # first tick of the chunk in _rows
        self._rows: list[tuple[float, float, float]] = []
        self._zero = (0.0, 0.0, 0.0)

    def values(self, k0: int, k1: int) -> np.ndarray:
        """The disturbance (m) of ticks k0..k1-1 (0 <= k0 <= k1; the terms' values, also
        beyond n_ticks) as a (k1 - k0, 3) array."""
        t = np.arange(k0, k1, dtype=float) / self.rate_hz
        table = np.zeros((len(t), 3))
        for j, term in enumerate(self.terms):
            if isinstance(term, Cutting):
                continue  # a load at the plant input, not an output disturbance
            for i, a in enumerate(AXES):
                if a in term.axes:
                    table[:, i] += term.values(t, self.seed, i, j)
        return table

    @property
    def array(self) -> np.ndarray:
        """The whole run's table, (n, 3) m (allocates it: for analysis of short runs)."""
        if self.n_ticks is None:
            raise ValueError("a disturbance without end has no whole-run table")
        return self.values(0, self.n_ticks)

    def at(self, k: int) -> tuple[float, float, float]:
        """The disturbance of tick k (m) per axis."""
        i = k - self._start
        if 0 <= i < len(self._rows):
            return self._rows[i]
        n = self.n_ticks
        if k < 0 or (n is not None and k >= n):
            return self._zero
        self._start = k - k % self.chunk_ticks
        end = self._start + self.chunk_ticks
        if n is not None:
            end = min(end, n)
        self._rows = [(float(x), float(y), float(z))
                      for x, y, z in self.values(self._start, end).tolist()]
        return self._rows[k - self._start]


def check_rate(terms: list[Term], rate_hz: float) -> None:
    """Refuse noise whose band reaches the Nyquist frequency (it would alias)."""
    for term in terms:
        if isinstance(term, Noise) and term.bandwidth_hz >= rate_hz / 2:
            raise ConfigError(f"noise bandwidth {term.bandwidth_hz:g} Hz must be below the "
                              f"Nyquist frequency {rate_hz / 2:g} Hz")


def _axes(sec: Section) -> tuple[str, ...]:
    raw = sec.raw("axes", default=list(AXES))
    if isinstance(raw, str):
        raw = list(raw)
    if not isinstance(raw, list) or not raw or any(a not in AXES for a in raw):
        raise ConfigError(f"{sec.where}.axes: expected a list of axes from x, y, z, got {raw!r}")
    return tuple(raw)


def parse_disturbance_text(text: str) -> list[Term]:
    """Disturbance terms from a `disturbance:` list in scenario syntax given as YAML text
    (the plant's `disturbance` parameter, the DAQ emulator's option); ConfigError if bad."""
    sec = parse_yaml(f"terms: {text}", "disturbance")
    return parse_disturbances(sec.sections("terms", []))


def parse_disturbances(sections: list[Section]) -> list[Term]:
    """Disturbance terms from scenario entries (`type: sinusoid|step|ramp|noise|cutting`)."""
    terms: list[Term] = []
    for sec in sections:
        kind = sec.string("type", choices=("sinusoid", "step", "ramp", "noise", "cutting"))
        term: Term
        if kind == "cutting":
            term = parse_cutting(sec)
        elif kind == "sinusoid":
            term = Sinusoid(
                sec.quantity("amplitude", "length"),
                sec.quantity("frequency", "angular_frequency", positive=True),
                sec.quantity("phase", "angle", default=0.0),
                _axes(sec))
        elif kind == "step":
            term = Step(sec.quantity("amplitude", "length"),
                        sec.quantity("time", "time", default=0.0), _axes(sec))
        elif kind == "ramp":
            term = Ramp(sec.quantity("rate", "velocity"),
                        sec.quantity("time", "time", default=0.0), _axes(sec))
        else:
            rms = sec.quantity("rms", "length")
            if rms < 0:
                raise ConfigError(f"{sec.where}.rms: must be >= 0")
            band_hz = sec.quantity("bandwidth", "frequency_hz", positive=True)
            term = Noise(rms, band_hz, _axes(sec))
        sec.finish()
        terms.append(term)
    return terms
