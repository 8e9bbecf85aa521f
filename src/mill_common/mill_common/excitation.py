"""Periodic multisine (sum-of-sines) excitation for system identification.

The thesis identified each axis from sum-of-sines experiments: an identification signal and a
verification signal with the same frequencies and different amplitudes, each repeated five
times and averaged. Here every line is an integer harmonic h of f0 = rate / P (P = samples per
period), so each period of the sampled signal is identical to the last bit and the DFT of one
period gives exact bins (no leakage from the excitation itself).

Units: V for the excitation, m for positions, s, Hz for design inputs, rad/s for frequencies.
The excitation is added to the output of a low-gain stabilising P controller (the
near-integrating axes drift open loop); `shape_for_position` sizes the lines for that loop.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike

from mill_common.lti import ModalSystem

__all__ = ["Multisine", "design_multisine", "shape_for_position", "verification_of",
           "schroeder_phases"]

# A period (s) is a whole number P of ticks when period * rate is within this of P (relative).
MAX_PERIOD_TICKS = 2**24  # one period of a multisine (4.7 h at 1 kHz) [ticks]
_WHOLE_TICKS_RTOL = 1e-6
# Slack (in harmonics) when rounding f_min / f0 up and f_max / f0 down: a band edge on a
# harmonic (f_min = 0.05 Hz of a 20 s period) keeps that line despite rounding.
_HARMONIC_SLACK = 1e-9
# The discrete plant's dt must equal 1/rate to this (relative).
_RATE_RTOL = 1e-9


@dataclass(frozen=True)
class Multisine:
    """x_k = sum_i a_i sin(2 pi h_i k / P + phi_i) (V), periodic with P ticks.

    `repetitions` periods are recorded and averaged after `transient_periods` leading periods
    that are discarded. `fade_in_ticks` (within the transient periods): the signal rises
    from 0 over its first ticks (a raised cosine), so the start excites no transient larger
    than the periodic regime.
    """

    rate_hz: float
    period_ticks: int
    harmonics: tuple[int, ...]
    amplitudes_v: tuple[float, ...]
    phases_rad: tuple[float, ...]
    repetitions: int = 5
    transient_periods: int = 1
    fade_in_ticks: int = 0

    def __post_init__(self) -> None:
        n = len(self.harmonics)
        if not 0 <= self.fade_in_ticks <= self.period_ticks * self.transient_periods:
            raise ValueError(f"fade_in_ticks must lie within the transient periods (0.."
                             f"{self.period_ticks * self.transient_periods}), got "
                             f"{self.fade_in_ticks}")
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ValueError(f"rate must be positive and finite, got {self.rate_hz} Hz")
        if self.period_ticks < 2:
            raise ValueError(f"period must be at least 2 ticks, got {self.period_ticks}")
        if n == 0:
            raise ValueError("a multisine needs at least one line")
        if len(self.amplitudes_v) != n or len(self.phases_rad) != n:
            raise ValueError(f"{n} harmonics but {len(self.amplitudes_v)} amplitudes and "
                             f"{len(self.phases_rad)} phases")
        h = np.asarray(self.harmonics)
        if np.any(h < 1) or np.any(2 * h >= self.period_ticks):
            raise ValueError(f"harmonics must lie in 1..{(self.period_ticks - 1) // 2} "
                             f"(below Nyquist), got {h.min()}..{h.max()}")
        if len(set(self.harmonics)) != n:
            raise ValueError("harmonics must be distinct")
        a = np.asarray(self.amplitudes_v, float)
        if not np.all(np.isfinite(a)) or np.any(a < 0):
            raise ValueError("amplitudes must be finite and >= 0")
        if not np.all(np.isfinite(self.phases_rad)):
            raise ValueError("phases must be finite")
        if self.repetitions < 1 or self.transient_periods < 0:
            raise ValueError("need repetitions >= 1 and transient_periods >= 0")

    @property
    def period_s(self) -> float:
        """Period (s)."""
        return self.period_ticks / self.rate_hz

    @property
    def frequencies_hz(self) -> np.ndarray:
        """Line frequencies (Hz)."""
        return np.asarray(self.harmonics, float) * self.rate_hz / self.period_ticks

    @property
    def frequencies_rad_s(self) -> np.ndarray:
        """Line frequencies (rad/s)."""
        return 2.0 * np.pi * self.frequencies_hz

    @property
    def n_ticks(self) -> int:
        """Ticks of a whole experiment: P (transient + repetitions)."""
        return self.period_ticks * (self.transient_periods + self.repetitions)

    @property
    def crest_factor(self) -> float:
        """Peak / RMS over one period on the tick grid."""
        x = self.table(self.period_ticks)
        return float(np.max(np.abs(x)) / np.sqrt(np.mean(x * x)))

    def _eval(self, k: np.ndarray) -> np.ndarray:
        # Integer phase index (h k mod P): exactly periodic, independent of the array length.
        p = self.period_ticks
        out = np.zeros(k.shape)
        for h, a, ph in zip(self.harmonics, self.amplitudes_v, self.phases_rad):
            out += a * np.sin((2.0 * np.pi / p) * ((h * k) % p) + ph)
        if self.fade_in_ticks:
            f = self.fade_in_ticks
            ramp = k < f
            out[ramp] *= 0.5 - 0.5 * np.cos(np.pi * k[ramp] / f)
        return out

    def value(self, k: int) -> float:
        """Excitation at tick k (V)."""
        return float(self._eval(np.array([int(k)], dtype=np.int64))[0])

    def table(self, n: int | None = None) -> np.ndarray:
        """Excitation at ticks 0..n-1 (V); n defaults to n_ticks. Entry k equals value(k)."""
        n = self.n_ticks if n is None else int(n)
        return self._eval(np.arange(n, dtype=np.int64))


def schroeder_phases(amplitudes: ArrayLike) -> np.ndarray:
    """Schroeder's low-crest-factor phases for lines with the given amplitudes (rad).

    phi_k = -2 pi sum_{l<k} (k - l) p_l, p_l the relative power of line l; for equal
    amplitudes this is -pi k (k - 1) / N.
    """
    a = np.asarray(amplitudes, float)
    pw = a * a
    tot = float(np.sum(pw))
    pw = pw / tot if tot > 0 else np.full(len(a), 1.0 / max(len(a), 1))
    k = np.arange(len(a))
    phi = np.array([-2.0 * np.pi * float(np.sum((i - k[:i]) * pw[:i])) for i in k])
    return np.mod(phi, 2.0 * np.pi)


def _log_harmonics(h_min: int, h_max: int, n_lines: int) -> tuple[int, ...]:
    if n_lines > h_max - h_min + 1:
        raise ValueError(f"{n_lines} lines do not fit between harmonics {h_min} and {h_max}: "
                         "lengthen the period or lower n_lines")
    h = np.rint(np.geomspace(h_min, h_max, n_lines)).astype(int)
    for i in range(1, n_lines):  # make strictly increasing, then pull back under h_max
        h[i] = max(h[i], h[i - 1] + 1)
    h[-1] = min(h[-1], h_max)
    for i in range(n_lines - 2, -1, -1):
        h[i] = min(h[i], h[i + 1] - 1)
    return tuple(int(v) for v in h)


def design_multisine(
    rate_hz: float,
    f_min_hz: float,
    f_max_hz: float,
    n_lines: int,
    period_s: float | None = None,
    repetitions: int = 5,
    transient_periods: int = 1,
    amplitudes_v: ArrayLike | None = None,
    position_amplitude_m: ArrayLike | None = None,
    plant: ModalSystem | None = None,
    kp_v_per_m: float | None = None,
    working_range_m: float = 2e-3,
    command_limit_v: float = 10.0,
) -> Multisine:
    """Log-spaced multisine on integer harmonics of f0 = 1 / period (period defaults to 1/f_min).

    Amplitudes: either `amplitudes_v` (V per line, scalar or one per line), or shaped with
    `shape_for_position` so that each line moves the axis by `position_amplitude_m` (m) in the
    nominal closed loop (`plant`: continuous ModalSystem, m/V; `kp_v_per_m`). Phases: Schroeder.
    """
    if not (0 < f_min_hz < f_max_hz < rate_hz / 2):
        raise ValueError(f"need 0 < f_min < f_max < rate/2, got {f_min_hz}, {f_max_hz} Hz at "
                         f"{rate_hz} Hz")
    if n_lines < 1:
        raise ValueError("n_lines must be >= 1")
    period_s = 1.0 / f_min_hz if period_s is None else float(period_s)
    if not period_s * rate_hz <= MAX_PERIOD_TICKS:  # before any table of a period is made
        raise ValueError(f"the period {period_s:g} s is {period_s * rate_hz:.3g} ticks at "
                         f"{rate_hz:g} Hz, above the limit of {MAX_PERIOD_TICKS} ticks")
    p = int(round(period_s * rate_hz))
    if p < 2 or abs(p - period_s * rate_hz) > _WHOLE_TICKS_RTOL * p:
        raise ValueError(f"the period {period_s} s is not a whole number of ticks at "
                         f"{rate_hz} Hz")
    f0 = rate_hz / p
    h_min = max(1, int(math.ceil(f_min_hz / f0 - _HARMONIC_SLACK)))
    h_max = min((p - 1) // 2, int(math.floor(f_max_hz / f0 + _HARMONIC_SLACK)))
    harmonics = _log_harmonics(h_min, h_max, n_lines)
    if amplitudes_v is not None:
        a = np.broadcast_to(np.asarray(amplitudes_v, float), (n_lines,))
    elif position_amplitude_m is not None and plant is not None and kp_v_per_m is not None:
        a = np.ones(n_lines)
    else:
        raise ValueError("give amplitudes_v, or position_amplitude_m with plant and kp_v_per_m")
    ms = Multisine(float(rate_hz), p, harmonics, tuple(float(v) for v in a),
                   tuple(float(v) for v in schroeder_phases(a)), int(repetitions),
                   int(transient_periods))
    if amplitudes_v is None:
        assert position_amplitude_m is not None and plant is not None and kp_v_per_m is not None
        ms = shape_for_position(ms, plant, kp_v_per_m, working_range_m,
                                position_amplitude_m=position_amplitude_m,
                                command_limit_v=command_limit_v)
    return ms


def _synth(p: int, harmonics: Sequence[int], amp: np.ndarray, phase: np.ndarray) -> np.ndarray:
    """One period of sum a sin(2 pi h k / P + phi) on the tick grid (FFT synthesis)."""
    spec = np.zeros(p // 2 + 1, complex)
    spec[np.asarray(harmonics)] = amp * np.exp(1j * (phase - np.pi / 2)) * (p / 2)
    return np.fft.irfft(spec, n=p)


def shape_for_position(
    ms: Multisine,
    plant: ModalSystem,
    kp_v_per_m: float,
    working_range_m: float = 2e-3,
    position_amplitude_m: ArrayLike | None = None,
    command_limit_v: float = 10.0,
    min_position_amplitude_m: float = 2e-8,
    phases_for: str = "position",
) -> Multisine:
    """Line amplitudes (V) that move the nominal closed loop by A_y (m) per line.

    plant: the continuous model (m/V), or its ZOH discretisation at the multisine's rate
    (then the prediction includes the sampling effects near Nyquist).

    Closed loop y = G / (1 + kp G) e, so |E_i| = A_y |1 + kp G(jw_i)| / |G(jw_i)|. A_y (m,
    scalar or one per line) defaults to working_range_m / number of lines. Everything is then
    scaled down so that the predicted peak position over a period (tick grid) stays within
    working_range_m and the predicted peaks of the excitation and of the plant input within
    command_limit_v. `phases_for='position'` picks Schroeder phases for the position spectrum,
    shifted by the closed-loop phase, so the position has a low crest factor; 'command' keeps
    ms's phases.
    Raises ValueError if the closed loop is unstable or the lines would end up smaller than
    min_position_amplitude_m (m).
    """
    if plant.dt is not None and abs(plant.dt * ms.rate_hz - 1.0) > _RATE_RTOL:
        raise ValueError(f"the discrete plant runs at {1 / plant.dt:g} Hz, the multisine at "
                         f"{ms.rate_hz:g} Hz")
    if not (working_range_m > 0 and command_limit_v > 0):
        raise ValueError("working range and command limit must be positive")
    a, b, c, d = plant.to_ss()
    if plant.is_discrete and d[0, 0] != 0:
        raise ValueError("the discrete plant must have no feedthrough (y_k before u_k)")
    cl_poles = np.linalg.eigvals(a - kp_v_per_m * (b @ c)) if a.size else np.zeros(0)
    unstable = (np.abs(cl_poles) >= 1) if plant.is_discrete else (cl_poles.real >= 0)
    if np.any(unstable):
        raise ValueError(f"the nominal loop with kp = {kp_v_per_m:g} V/m is not stable "
                         f"(closed-loop poles {np.round(cl_poles, 4)})")
    n = len(ms.harmonics)
    a_y = np.broadcast_to(np.asarray(
        working_range_m / n if position_amplitude_m is None else position_amplitude_m, float),
        (n,))
    if not np.all(a_y > 0):
        raise ValueError("position amplitudes must be positive")
    g = plant.freqresp(ms.frequencies_rad_s)
    if np.any(np.abs(g) == 0):
        raise ValueError("the plant has a zero on an excited line")
    s = 1.0 / (1.0 + kp_v_per_m * g)  # e -> plant input
    t = g * s  # e -> position
    amp_e = a_y / np.abs(t)
    if phases_for == "position":
        phase_e = np.mod(schroeder_phases(a_y) - np.angle(t), 2 * np.pi)
    elif phases_for == "command":
        phase_e = np.asarray(ms.phases_rad, float)
    else:
        raise ValueError(f"phases_for must be 'position' or 'command', got {phases_for!r}")
    p = ms.period_ticks
    peak_y = np.max(np.abs(_synth(p, ms.harmonics, amp_e * np.abs(t), phase_e + np.angle(t))))
    peak_u = np.max(np.abs(_synth(p, ms.harmonics, amp_e * np.abs(s), phase_e + np.angle(s))))
    peak_e = np.max(np.abs(_synth(p, ms.harmonics, amp_e, phase_e)))
    scale = min(1.0, working_range_m / peak_y, command_limit_v / peak_u,
                command_limit_v / peak_e)
    if np.min(a_y) * scale < min_position_amplitude_m:
        raise ValueError(
            f"cannot excite {n} lines: to keep the predicted peak position within "
            f"{working_range_m * 1e3:g} mm and the command within {command_limit_v:g} V each "
            f"line would move {np.min(a_y) * scale * 1e9:.3g} nm, below the "
            f"{min_position_amplitude_m * 1e9:g} nm minimum")
    return replace(ms, amplitudes_v=tuple(float(v) for v in amp_e * scale),
                   phases_rad=tuple(float(v) for v in phase_e))


def verification_of(ms: Multisine, amplitude_scale: float = 0.7,
                    phase_seed: int | None = None) -> Multisine:
    """A verification signal: same lines, amplitudes times amplitude_scale, new phases.

    phase_seed None: the phases negated (the time-reversed signal: same crest factor, a
    different waveform); an int: uniform random phases from that seed.
    """
    if not amplitude_scale > 0:
        raise ValueError("amplitude_scale must be positive")
    if phase_seed is None:
        ph = np.mod(-np.asarray(ms.phases_rad, float), 2 * np.pi)
    else:
        ph = np.random.default_rng(phase_seed).uniform(0, 2 * np.pi, len(ms.harmonics))
    return replace(ms, amplitudes_v=tuple(float(v) * amplitude_scale for v in ms.amplitudes_v),
                   phases_rad=tuple(float(v) for v in ph))


# -- designed from data (commissioning) ----------------------------------------------------

def probe_harmonics(period_ticks: int, rate_hz: float, w_min_rad_s: float,
                    w_max_rad_s: float, rel_spacing: float) -> tuple[int, ...]:
    """Harmonics of a P-tick period from w_min to w_max (rad/s): every harmonic where their
    spacing is finer than `rel_spacing` of the frequency, above that log-spaced at it (a
    lightly damped mode of damping ratio >= rel_spacing / 2 falls between no two lines)."""
    w0 = 2.0 * math.pi * rate_hz / period_ticks
    h_min = max(1, int(math.ceil(w_min_rad_s / w0 - _HARMONIC_SLACK)))
    h_max = min((period_ticks - 1) // 2, int(math.floor(w_max_rad_s / w0 + _HARMONIC_SLACK)))
    out: list[int] = []
    h = h_min
    while h <= h_max:
        out.append(h)
        h = max(h + 1, int(math.floor(h * (1.0 + rel_spacing))))
    return tuple(out)


def allocate_lines(wanted: dict[str, Sequence[float]], period_ticks: int, rate_hz: float,
                   avoid_rad_s: Sequence[float] = (), avoid_bins: int = 2,
                   round_robin_to: int = 0,
                   first: dict[str, Sequence[float]] | None = None,
                   ) -> dict[str, tuple[int, ...]]:
    """Disjoint harmonics of a P-tick period for several axes (interleaved lines).

    Harmonics 1..round_robin_to go to the axes in turn (x, y, z, x, ...: the few lowest
    harmonics shared out evenly); then each axis takes the harmonics nearest to its `first`
    frequencies (rad/s: around a resonance), where free; then each wanted frequency of
    each axis takes the nearest free harmonic, in order of frequency; one with no free
    harmonic within a factor 1.25 is dropped. Harmonics within `avoid_bins` of an
    `avoid_rad_s` frequency (a disturbance's tone) are never used."""
    w0 = 2.0 * math.pi * rate_hz / period_ticks
    h_top = (period_ticks - 1) // 2
    taken: set[int] = set()
    for w in avoid_rad_s:
        c = w / w0
        taken.update(range(max(1, int(math.floor(c - avoid_bins))),
                           int(math.ceil(c + avoid_bins)) + 1))
    axes = list(wanted)
    out: dict[str, list[int]] = {a: [] for a in axes}
    turn = 0
    for h in range(1, min(round_robin_to, h_top) + 1):
        if h in taken:
            continue
        out[axes[turn % len(axes)]].append(h)
        taken.add(h)
        turn += 1
    for a, ws in (first or {}).items():
        for w in ws:
            h = int(round(w / w0))
            if 1 <= h <= h_top and h not in taken:
                taken.add(h)
                out[a].append(h)
    floor = (round_robin_to + 0.5) * w0
    requests = sorted((w, i, a) for i, (a, ws) in enumerate(wanted.items()) for w in ws
                      if w > floor)
    for w, _, a in requests:
        best = _nearest_free(w / w0, taken, h_top)
        if best is None or not (w / 1.25 <= best * w0 <= w * 1.25):
            continue
        taken.add(best)
        out[a].append(best)
    return {a: tuple(sorted(hs)) for a, hs in out.items()}


def _nearest_free(c: float, taken: set[int], h_top: int) -> int | None:
    """The harmonic in 1..h_top nearest to c (in harmonics) that is not taken."""
    base = min(max(int(round(c)), 1), h_top)
    for d in range(h_top):
        for h in ((base,) if d == 0 else (base - d, base + d)):
            if 1 <= h <= h_top and h not in taken:
                return h
    return None


def _peak(p: int, harmonics: Sequence[int], amp: np.ndarray, phase: np.ndarray) -> float:
    return float(np.max(np.abs(_synth(p, harmonics, amp, phase))))


def shape_lines(rate_hz: float, period_ticks: int, harmonics: Sequence[int],
                position_per_v: ArrayLike, command_per_v: ArrayLike, working_range_m: float,
                command_limit_v: float, verification_scale: float | None = None,
                ) -> tuple[np.ndarray, np.ndarray]:
    """(amplitudes V, phases rad) of excitation lines added to a holding law's command.

    `position_per_v` (m/V) and `command_per_v` (V/V) are the loop's responses from the
    excitation to the position and to the plant input at the lines (G S and S, from a probe
    or a bound). Every line moves the axis by the same amount (position phases
    Schroeder's), as much as the predicted peak position (`working_range_m`) allows; lines
    whose volts would make the predicted peak command (of the excitation and of the plant
    input) exceed `command_limit_v` first are capped in volts, only as far as needed for
    the position to be the binding limit. `verification_scale`: the signal of the same lines
    at that fraction of the amplitudes, its position waveform time-reversed."""
    t = np.asarray(position_per_v, complex)
    s = np.asarray(command_per_v, complex)
    p = int(period_ticks)
    if len(harmonics) == 0:
        return np.zeros(0), np.zeros(0)
    e0 = 1.0 / np.abs(t)  # V per unit of position amplitude

    def peaks(cap: float) -> tuple[float, float, np.ndarray, np.ndarray]:
        e = np.minimum(e0, cap)
        ph = np.mod(schroeder_phases(e * np.abs(t)) - np.angle(t), 2 * np.pi)
        py = _peak(p, harmonics, e * np.abs(t), ph + np.angle(t))
        pu = max(_peak(p, harmonics, e * np.abs(s), ph + np.angle(s)), _peak(p, harmonics, e, ph))
        return working_range_m / py, command_limit_v / pu, e, ph

    cap = float(np.max(e0))
    by_y, by_u, _, _ = peaks(cap)
    if by_u < by_y:  # the command binds first: cap the most expensive lines
        lo, hi = float(np.min(e0)) * 1e-3, cap
        for _ in range(40):
            mid = math.sqrt(lo * hi)
            by_y, by_u, _, _ = peaks(mid)
            if by_y <= by_u:
                lo = mid
            else:
                hi = mid
        cap = lo
    by_y, by_u, e, ph = peaks(cap)
    amp = e * min(by_y, by_u)
    if verification_scale is not None:
        ph = np.mod(-schroeder_phases(e * np.abs(t)) - np.angle(t), 2 * np.pi)
        amp = amp * verification_scale
    return amp, ph
