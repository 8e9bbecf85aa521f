"""Identification where the response depends on the excitation's amplitude (a describing-
function view of a nonlinearity such as stick-slip friction).

The identification and verification multisines excite the same lines at two amplitudes
(the verification at 0.7 x): a linear plant answers both with the same FRF (within the
noise), a plant with dry friction does not where the motion is slow (the low lines, a
lightly damped pair's resonance): friction's describing function depends on the amplitude.
`linear_lines` marks the lines where the two agree; the others are left out of the order
search and of the frequency-domain fit, and the order is the smallest whose relative error
there is within the distortion left (`choose_order`).

The time-domain output-error refinement is then no better than the data: its cost is
dominated by the largest, slowest lines, exactly the ones friction distorts, and it can
move an in-band pole far (Z's -607 rad/s to -125) or trade it for an undamped pair above
the band. `refit_if_nonlinear` keeps the refined model unless the frequency-domain fit of
the linear lines fits them better by more than half AMPLITUDE_REL (RMS relative error; on
a linear machine both fit to a fraction of a percent and the refined model stays); then the
frequency-domain model is the result, its roots' 1-sigma the difference between the models
fitted to the two amplitudes' FRFs (what the nonlinearity moves them by).

Units: rad/s; FRFs in m/V, sampled (ZOH), as `frf_at_lines` measures them.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from mill_common.lti import modal_from_tf
from mill_plant.ident_frf import fit_percent, periodic_average
from mill_plant.ident_order import Candidate, OrderSearch, stable_fit
from mill_plant.ident_output_error import match_roots
from mill_plant.ident_zoh import simulate_zoh
from mill_plant.identification import IdentResult

__all__ = ["AMPLITUDE_REL", "linear_lines", "relative_error", "choose_order",
           "refit_if_nonlinear"]

AMPLITUDE_REL = 0.03  # a line whose response moves more than this between the amplitudes
NOISE_SIGMAS = 3.0  # ... and more than this many standard errors of the two FRFs
MIN_LINEAR_LINES = 6  # fewer linear lines than this: every line is used (nothing to judge)


def linear_lines(g_a: np.ndarray, g_b: np.ndarray, var_a: np.ndarray | None = None,
                 var_b: np.ndarray | None = None, rel: float = AMPLITUDE_REL) -> np.ndarray:
    """Mask of the lines where the FRFs measured at two amplitudes (m/V) agree: within
    `rel` of |g_a|, or within NOISE_SIGMAS standard errors (variances (m/V)^2, NaN or None:
    no noise bound) of their difference."""
    g_a, g_b = np.asarray(g_a, complex), np.asarray(g_b, complex)
    diff = np.abs(g_a - g_b)
    bound = rel * np.abs(g_a)
    if var_a is not None and var_b is not None:
        var = np.asarray(var_a, float) + np.asarray(var_b, float)
        noise = NOISE_SIGMAS * np.sqrt(np.where(np.isfinite(var), var, 0.0))
        bound = np.maximum(bound, noise)
    ok = diff <= bound
    return ok if int(ok.sum()) >= MIN_LINEAR_LINES else np.ones(len(ok), bool)


def relative_error(g: np.ndarray, model: np.ndarray, mask: np.ndarray) -> float:
    """RMS of |model / g - 1| over the masked lines."""
    g, model = np.asarray(g, complex)[mask], np.asarray(model, complex)[mask]
    return float(np.sqrt(np.mean(np.abs(model / g - 1.0) ** 2)))


def choose_order(search: OrderSearch, w: np.ndarray, g_val: np.ndarray, dt: float,
                 tol: float = 0.5 * AMPLITUDE_REL) -> Candidate:
    """The candidate of an order search run on the linear lines (w rad/s, the verification
    FRF g_val m/V, sampled at period dt s) with the fewest poles, then zeros, whose
    relative error on g_val is within `tol` of the best candidate's: at the linear lines
    the distortion that is left (a share of AMPLITUDE_REL) bounds what a model can match,
    and a model that fits it better with more roots adds near-cancelling pairs."""
    w = np.asarray(w, float)
    g = np.asarray(g_val, complex) * np.exp(0.5j * w * dt)
    every = np.ones(len(w), bool)
    err = [relative_error(g, np.polyval(c.num, 1j * w) / np.polyval(c.den, 1j * w), every)
           for c in search.candidates]
    best = min(err)
    return next(c for c, e in zip(search.candidates, err) if e <= best + tol)


def _sigmas(ref: np.ndarray, other: np.ndarray) -> np.ndarray:
    """Per root of `ref` the (|dRe|, |dIm|) to its match in `other`, packed complex."""
    d = match_roots(other, ref) - ref
    d = np.where(np.isfinite(d), d, ref)  # unmatched: as uncertain as itself
    return np.abs(d.real) + 1j * np.abs(d.imag)


def _minimum_phase_below(num: np.ndarray, den: np.ndarray, w_min: float
                         ) -> tuple[np.ndarray, np.ndarray]:
    """num/den with right-half-plane zeros slower than `w_min` (rad/s: not determined by
    the lines) reflected into the left half-plane (|num(jw)| kept)."""
    num = np.trim_zeros(np.asarray(num, float), "f")
    z = np.roots(num)
    slow = (z.real > 0) & (np.abs(z) < w_min)
    if not slow.any():
        return num, den
    z = np.where(slow, -z.real + 1j * z.imag, z)
    return float(num[0]) * np.real(np.poly(z)), den


def _time_fit(num: np.ndarray, den: np.ndarray, u: np.ndarray, y: np.ndarray,
              period_ticks: int, repetitions: int | None, transient: int,
              rate_hz: float) -> tuple[float, np.ndarray, np.ndarray]:
    """(eq. 2.2 %, measured and simulated averaged period) of the model from rest, its
    offset re-estimated."""
    ys = simulate_zoh(num, den, u, rate_hz)
    ys = ys + float(np.mean(y - ys))
    meas = periodic_average(u, y, period_ticks, repetitions, transient).y_avg
    sim = periodic_average(u, ys, period_ticks, repetitions, transient).y_avg
    return fit_percent(meas, sim), meas, sim


def refit_if_nonlinear(res: IdentResult, mask: np.ndarray, g_val: np.ndarray,
                       u_id: np.ndarray, y_id: np.ndarray, u_val: np.ndarray,
                       y_val: np.ndarray, period_ticks: int, repetitions: int | None,
                       val_repetitions: int | None, transient: int,
                       tol: float = 0.5 * AMPLITUDE_REL) -> tuple[IdentResult, bool]:
    """(the result, whether it is the frequency-domain model): `res` unless the model
    fitted to the identification FRF at the linear lines (`mask`) fits them better by more
    than `tol` (RMS relative error; see the module docstring). u (V), y (m): the records
    the result was identified and verified on."""
    mask = np.asarray(mask, bool)
    n, m = len(res.poles), len(res.zeros)
    w, dt = res.w, 1.0 / res.rate_hz
    shift = np.exp(0.5j * w * dt)  # sampled FRF of a ZOH-driven plant ~ G(jw) e^{-jwT/2}
    g_id = res.g_meas * shift
    try:
        num, den = _minimum_phase_below(*stable_fit(w[mask], g_id[mask], n, m),
                                        float(w[mask].min()) / 3.0)
        vnum, vden = stable_fit(w[mask], (np.asarray(g_val, complex) * shift)[mask], n, m)
    except (ValueError, np.linalg.LinAlgError):  # too few lines for the order: no judge
        return res, False
    model_ct = np.polyval(num, 1j * w) / np.polyval(den, 1j * w)
    e_fd = relative_error(g_id, model_ct, mask)
    e_oe = relative_error(g_id, res.g_model_ct, mask)
    if not np.isfinite(e_fd) or (np.isfinite(e_oe) and e_oe <= e_fd + tol):
        return res, False
    poles, zeros = np.roots(den), np.roots(num)
    g_model = modal_from_tf(num, den).discretize(dt, "zoh").freqresp(w)
    fit_id, y_meas, y_sim = _time_fit(num, den, u_id, y_id, period_ticks, repetitions,
                                      transient, res.rate_hz)
    fit_val, yv_meas, yv_sim = _time_fit(num, den, u_val, y_val, period_ticks,
                                         val_repetitions, transient, res.rate_hz)
    return replace(
        res, num=num, den=den, poles=poles, zeros=zeros,
        pole_uncertainty=_sigmas(poles, np.roots(vden)),
        zero_uncertainty=_sigmas(zeros, np.roots(vnum)),
        fit_id_percent=fit_id, fit_val_percent=fit_val,
        fit_id_freq_percent=fit_percent(res.g_meas, g_model),
        fit_val_freq_percent=fit_percent(np.asarray(g_val, complex), g_model),
        g_model=g_model, g_model_ct=model_ct, y_id_meas=y_meas, y_id_sim=y_sim,
        y_val_meas=yv_meas, y_val_sim=yv_sim, num_freq=num, den_freq=den), True
