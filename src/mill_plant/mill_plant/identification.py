"""Axis identification from periodic (multisine) closed-loop experiments.

The procedure follows the thesis (chapter 2): a sum-of-sines excitation is added to the output
of a low-gain stabilising P controller, several periods are recorded, and a continuous-time
transfer function from the plant input (the command actually applied, V) to the encoder
position (m) is fitted. The fit is scored with eq. 2.2, fit% = 100 (1 - ||x - x^|| /
||x - mean(x)||), in the time domain (output over the averaged periods) and in the frequency
domain (FRF at the excited lines), for the identification and the verification record.

Steps of `identify`, one module each:
1. `ident_frf` (`periodic_average`, `frf_at_lines`): the FRF at the excited lines from the DFT
   of the averaged period (exact bins: the lines are integer harmonics of the period).
2. `ident_levy` (`fit_tf_frequency`): a continuous-time TF fitted to that FRF (Levy, then
   Sanathanan-Koerner iterations, frequency-scaled, relative-error weights by default; with
   `stable_start`, where it has poles in the right half-plane, the nearest stable model,
   `ident_order.stable_fit`) -- the starting model.
3. `ident_output_error` (`refine_time_domain`): output-error refinement on the raw record,
   simulated by exact ZOH from rest (`ident_zoh`), with a stable parametrisation; pole and
   zero uncertainties from its Jacobian.
This module holds the procedure and its result; it re-exports the steps' public names.

Why the raw record, from rest, and not the averaged periods in steady state: the X and Y axes
are near-integrating (open-loop poles -0.0095 and -0.0080 rad/s); under the low-gain P loop a
closed-loop pole sits next to the slow zero (about -0.024 rad/s, time constant about 40 s),
so one discarded period of 20 s leaves about 60 % of the start-up transient in the "periodic"
data. A steady-state simulation cannot reproduce that transient and biases the fit; the raw
record simulated from the known initial state (the machine at rest, plus an estimated
encoder offset) reproduces it exactly, and the transient even carries information about the
dynamics below the excited band. Poles and zeros below about a third of the lowest line (see
`IdentResult.in_band`) are poorly determined by the data: they are reported with their
1-sigma uncertainty and should not be trusted beyond it.

Units: SI inside (V, m, s, rad/s); `IdentResult.num_um` gives the numerator in the thesis's
um/V (the denominator is the same in either unit).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from mill_common.lti import ModalSystem, modal_from_tf
from mill_plant.ident_frf import (
    LineFrf,
    PeriodicAverage,
    Signal,
    as_segments,
    fit_percent,
    frf_at_lines,
    periodic_average,
)
from mill_plant.ident_levy import check_order, fit_tf_frequency
from mill_plant.ident_order import stable_fit
from mill_plant.ident_output_error import TimeFit, refine_time_domain
from mill_plant.ident_zoh import simulate_zoh

if TYPE_CHECKING:
    from mill_common.excitation import Multisine

__all__ = ["PeriodicAverage", "LineFrf", "Record", "TimeFit", "IdentResult",
           "periodic_average", "frf_at_lines", "fit_tf_frequency", "refine_time_domain",
           "simulate_zoh", "fit_percent", "identify"]


# -- the whole procedure -----------------------------------------------------------------

@dataclass(frozen=True)
class Record:
    """One periodic experiment: plant input u (V) and encoder output y (m) per tick.

    u and y may be sequences of segments: repeated runs of the same experiment, each starting
    from rest (do not splice runs into one array: the simulation from rest would not match).
    Each segment drops its own transient periods; `repetitions` periods are averaged per
    segment (None: every whole period after the transient).
    """

    u: Signal
    y: Signal
    period_ticks: int
    repetitions: int | None
    transient_periods: int
    harmonics: tuple[int, ...]

    @classmethod
    def from_multisine(cls, ms: Multisine, u: Signal, y: Signal) -> Record:
        """Record of an experiment (or of repeated runs) with a mill_common.excitation
        Multisine."""
        return cls(u, y, ms.period_ticks, ms.repetitions, ms.transient_periods,
                   tuple(ms.harmonics))


@dataclass(frozen=True)
class IdentResult:
    """Identified axis model G(s) = num / den (m/V) and its scores (eq. 2.2, %).

    pole/zero uncertainties are 1-sigma of (Re, Im) packed as complex numbers (rad/s).
    g_model is the model's ZOH-sampled FRF (what sampled data measures), g_model_ct the
    continuous one. Time-domain arrays cover one averaged period (t in s, y in m).
    """

    num: np.ndarray
    den: np.ndarray
    poles: np.ndarray
    zeros: np.ndarray
    pole_uncertainty: np.ndarray
    zero_uncertainty: np.ndarray
    fit_id_percent: float
    fit_val_percent: float | None
    fit_id_freq_percent: float
    fit_val_freq_percent: float | None
    band_rad_s: tuple[float, float]
    rate_hz: float
    offset_m: float
    w: np.ndarray
    g_meas: np.ndarray
    g_var: np.ndarray
    g_model: np.ndarray
    g_model_ct: np.ndarray
    t: np.ndarray
    y_id_meas: np.ndarray
    y_id_sim: np.ndarray
    num_freq: np.ndarray  # the frequency-domain starting model (m/V)
    den_freq: np.ndarray
    g_val_meas: np.ndarray | None = None
    y_val_meas: np.ndarray | None = None
    y_val_sim: np.ndarray | None = None
    extra: dict = field(default_factory=dict, compare=False, repr=False)

    @property
    def num_um(self) -> np.ndarray:
        """Numerator in um/V (the thesis's units); `den` is the same in either unit."""
        return self.num * 1e6

    def model(self) -> ModalSystem:
        """Continuous modal realisation (m/V)."""
        return modal_from_tf(self.num, self.den)

    def in_band(self, p: complex) -> bool:
        """Whether a pole or zero (rad/s) lies where the excitation determines it:
        w_min / 3 < |p| < 3 w_max."""
        lo, hi = self.band_rad_s
        return bool(lo / 3.0 < abs(p) < 3.0 * hi)


def _average(segs: list[tuple[np.ndarray, np.ndarray]], rec: Record) -> PeriodicAverage:
    """Periods of all segments (each without its transient) averaged together."""
    parts = [periodic_average(a, b, rec.period_ticks, rec.repetitions, rec.transient_periods)
             for a, b in segs]
    if len(parts) == 1:
        return parts[0]
    return PeriodicAverage.of_periods(np.vstack([q.u_periods for q in parts]),
                                      np.vstack([q.y_periods for q in parts]))


def _frf_of(segs: list[tuple[np.ndarray, np.ndarray]],
            rec: Record) -> tuple[PeriodicAverage, LineFrf]:
    avg = _average(segs, rec)
    return avg, frf_at_lines(avg.u_avg, avg.y_avg, rec.harmonics, avg.u_periods,
                             avg.y_periods)


def _split(x: np.ndarray, segs: list[tuple[np.ndarray, np.ndarray]]) -> list[np.ndarray]:
    return np.split(x, np.cumsum([len(a) for a, _ in segs])[:-1])


def identify(u: Signal, y: Signal, rate_hz: float, period_ticks: int,
             repetitions: int | None, transient_periods: int, harmonics: Sequence[int],
             n_poles: int, n_zeros: int,
             verify: Record | tuple[Signal, Signal] | None = None,
             initial_state: str = "rest", stable_start: bool = False) -> IdentResult:
    """Identify num/den (m/V) from a periodic record (u in V, y in m, from rest at tick 0).

    The output-error refinement starts from the Levy/SK fit (a pole it puts in the right
    half-plane reflected by the stable parametrisation) or, with `stable_start`, from the
    nearest stable model (`ident_order.stable_fit`, as commissioning's order search fits).

    u and y may be sequences of segments (repeated runs, each from rest; see Record).
    `verify`: a Record with the same frequencies (or (u, y) with the identification record's
    period, repetitions and harmonics); its fits use the identified model with only the
    encoder offset (per segment) re-estimated.
    """
    rec = Record(u, y, int(period_ticks), None if repetitions is None else int(repetitions),
                 int(transient_periods), tuple(int(h) for h in harmonics))
    segs = as_segments(rec.u, rec.y)
    check_order(n_poles, n_zeros, len(rec.harmonics))
    avg, frf = _frf_of(segs, rec)
    dt = 1.0 / rate_hz
    w = 2.0 * np.pi * np.asarray(rec.harmonics, float) * rate_hz / rec.period_ticks
    # The sampled FRF of a ZOH-driven strictly proper plant is about G(jw) e^{-jwT/2}.
    fit = stable_fit if stable_start else fit_tf_frequency
    num0, den0 = fit(w, frf.g * np.exp(0.5j * w * dt), n_poles, n_zeros)
    tf = refine_time_domain(num0, den0, [a for a, _ in segs], [b for _, b in segs], rate_hz,
                            initial_state=initial_state, w_ref=float(np.sqrt(w.min() * w.max())))
    model = modal_from_tf(tf.num, tf.den)
    g_model = model.discretize(dt, "zoh").freqresp(w)
    t = np.arange(rec.period_ticks) * dt
    y_id_sim = _average([(a, ys) for (a, _), ys in zip(segs, _split(tf.y_sim, segs))],
                        rec).y_avg

    fit_val = fit_val_f = None
    g_val = y_val_meas = y_val_sim = None
    if verify is not None:
        vrec = verify if isinstance(verify, Record) else Record(
            verify[0], verify[1], rec.period_ticks, rec.repetitions, rec.transient_periods,
            rec.harmonics)
        if tuple(vrec.harmonics) != rec.harmonics or vrec.period_ticks != rec.period_ticks:
            raise ValueError("the verification record must excite the same lines")
        vsegs = as_segments(vrec.u, vrec.y)
        vavg, vfrf = _frf_of(vsegs, vrec)
        sims = []
        for a, b in vsegs:
            ys = simulate_zoh(tf.num, tf.den, a, rate_hz)
            sims.append((a, ys + float(np.mean(b - ys))))  # only the offset is re-estimated
        g_val = vfrf.g
        y_val_meas = vavg.y_avg
        y_val_sim = _average(sims, vrec).y_avg
        fit_val = fit_percent(y_val_meas, y_val_sim)
        fit_val_f = fit_percent(g_val, g_model)

    return IdentResult(
        num=tf.num, den=tf.den, poles=tf.poles, zeros=tf.zeros,
        pole_uncertainty=tf.pole_sigma, zero_uncertainty=tf.zero_sigma,
        fit_id_percent=fit_percent(avg.y_avg, y_id_sim), fit_val_percent=fit_val,
        fit_id_freq_percent=fit_percent(frf.g, g_model), fit_val_freq_percent=fit_val_f,
        band_rad_s=(float(w.min()), float(w.max())), rate_hz=float(rate_hz),
        offset_m=tf.offset_m, w=w, g_meas=frf.g, g_var=frf.g_var, g_model=g_model,
        g_model_ct=model.freqresp(w), t=t, y_id_meas=avg.y_avg, y_id_sim=y_id_sim,
        num_freq=num0, den_freq=den0, g_val_meas=g_val, y_val_meas=y_val_meas,
        y_val_sim=y_val_sim, extra={"nfev": tf.nfev, "residual_rms_m": tf.residual_rms_m,
                                    "offsets_m": tf.offsets_m},
    )
