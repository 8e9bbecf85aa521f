"""Axis identification from periodic (multisine) closed-loop experiments.

The procedure follows the thesis (chapter 2): a sum-of-sines excitation is added to the output
of a low-gain stabilising P controller, several periods are recorded, and a continuous-time
transfer function from the plant input (the command actually applied, V) to the encoder
position (m) is fitted. The fit is scored with eq. 2.2, fit% = 100 (1 - ||x - x^|| /
||x - mean(x)||), in the time domain (output over the averaged periods) and in the frequency
domain (FRF at the excited lines), for the identification and the verification record.

Steps of `identify`:
1. `periodic_average` and `frf_at_lines`: the FRF at the excited lines from the DFT of the
   averaged period (exact bins: the lines are integer harmonics of the period).
2. `fit_tf_frequency`: a continuous-time TF fitted to that FRF (Levy, then Sanathanan-Koerner
   iterations, frequency-scaled, relative-error weights by default) -- the starting model.
3. `refine_time_domain`: output-error refinement on the raw record, simulated by exact ZOH from
   rest, with a stable parametrisation; pole and zero uncertainties from its Jacobian.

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

Units: SI inside (V, m, s, rad/s); `IdentResult.num_um` / `den_um` give the thesis's um/V.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import scipy.optimize
import scipy.signal
from numpy.typing import ArrayLike

from mill_common.lti import ModalSystem, modal_from_tf

if TYPE_CHECKING:
    from mill_plant.excitation import Multisine

__all__ = ["PeriodicAverage", "LineFrf", "Record", "TimeFit", "IdentResult",
           "periodic_average", "frf_at_lines", "fit_tf_frequency", "refine_time_domain",
           "simulate_zoh", "fit_percent", "identify"]


# One experiment's samples, or several separate experiments (segments), each from its start.
Signal = np.ndarray | Sequence[np.ndarray]


def _segments(u: Signal, y: Signal) -> list[tuple[np.ndarray, np.ndarray]]:
    """[(u, y)] per segment: a list/tuple of 1-D arrays is several experiments."""
    multi = isinstance(u, (list, tuple)) and len(u) > 0 and np.ndim(u[0]) == 1
    us = list(u) if multi else [u]
    ys = list(y) if multi else [y]
    if len(us) != len(ys):
        raise ValueError(f"{len(us)} input segments but {len(ys)} output segments")
    out = []
    for a, b in zip(us, ys):
        a = np.asarray(a, float).ravel()
        b = np.asarray(b, float).ravel()
        if len(a) != len(b):
            raise ValueError(f"input and output lengths differ: {len(a)} and {len(b)} ticks")
        out.append((a, b))
    return out


# -- averaging and FRF ------------------------------------------------------------------

class PeriodicAverage(NamedTuple):
    """Averaged period of input (V) and output (m), their per-sample standard errors across
    repetitions, and the kept periods (repetitions x P) for line-wise statistics."""

    u_avg: np.ndarray
    y_avg: np.ndarray
    u_se: np.ndarray
    y_se: np.ndarray
    u_periods: np.ndarray
    y_periods: np.ndarray


def periodic_average(u: np.ndarray, y: np.ndarray, period_ticks: int, repetitions: int | None,
                     transient_periods: int = 1) -> PeriodicAverage:
    """Drop `transient_periods`, then average `repetitions` periods of P ticks (all whole
    periods that remain if repetitions is None). Needs at least transient + 2 periods."""
    u = np.asarray(u, float).ravel()
    y = np.asarray(y, float).ravel()
    p = int(period_ticks)
    if p < 2:
        raise ValueError(f"period must be at least 2 ticks, got {period_ticks}")
    if len(u) != len(y):
        raise ValueError(f"input and output lengths differ: {len(u)} and {len(y)} ticks")
    if transient_periods < 0:
        raise ValueError("transient_periods must be >= 0")
    have = len(u) / p
    need = transient_periods + max(2, repetitions or 2)
    if have < need:
        raise ValueError(f"too few periods: got {have:.3g} periods of {p} ticks, need at "
                         f"least {need}")
    r = int(have) - transient_periods if repetitions is None else int(repetitions)
    sl = slice(transient_periods * p, (transient_periods + r) * p)
    up = u[sl].reshape(r, p)
    yp = y[sl].reshape(r, p)
    return PeriodicAverage(up.mean(0), yp.mean(0), up.std(0, ddof=1) / np.sqrt(r),
                           yp.std(0, ddof=1) / np.sqrt(r), up, yp)


class LineFrf(NamedTuple):
    """FRF at the excited lines: g (m/V), its variance (m/V)^2 (standard error squared, from
    the repetitions; NaN without them), and the line spectra of input (V) and output (m)."""

    g: np.ndarray
    g_var: np.ndarray
    u_lines: np.ndarray
    y_lines: np.ndarray


def frf_at_lines(u_avg: np.ndarray, y_avg: np.ndarray, harmonics: Sequence[int],
                 u_periods: np.ndarray | None = None,
                 y_periods: np.ndarray | None = None) -> LineFrf:
    """G = Y / U at harmonics h of one averaged period (DFT bins h; exact for integer periods).

    With the single periods (repetitions x P) the line-wise variance of the mean is estimated
    from the per-period FRFs: var(G) = var_r(G_r) / R.
    """
    u_avg = np.asarray(u_avg, float)
    y_avg = np.asarray(y_avg, float)
    p = len(u_avg)
    h = np.asarray(harmonics, int)
    if len(y_avg) != p:
        raise ValueError("input and output periods differ in length")
    if h.size == 0 or np.any(h < 1) or np.any(2 * h >= p):
        raise ValueError(f"harmonics must lie in 1..{(p - 1) // 2}")
    uf = np.fft.rfft(u_avg)[h] * (2.0 / p)
    yf = np.fft.rfft(y_avg)[h] * (2.0 / p)
    if np.any(uf == 0):
        raise ValueError("the input has no energy on some excited line")
    g = yf / uf
    var = np.full(h.shape, np.nan)
    if u_periods is not None and y_periods is not None and len(u_periods) >= 2:
        gr = np.fft.rfft(y_periods, axis=1)[:, h] / np.fft.rfft(u_periods, axis=1)[:, h]
        var = np.var(gr, axis=0, ddof=1) / len(gr)
    return LineFrf(g, var, uf, yf)


def fit_percent(x: np.ndarray, x_hat: np.ndarray) -> float:
    """Eq. 2.2: 100 (1 - ||x - x^|| / ||x - mean(x)||); real or complex data."""
    x = np.asarray(x).ravel()
    x_hat = np.asarray(x_hat).ravel()
    if x.shape != x_hat.shape:
        raise ValueError(f"shapes differ: {x.shape} and {x_hat.shape}")
    den = np.linalg.norm(x - np.mean(x))
    if den == 0:
        raise ValueError("the measured data is constant: the fit is undefined")
    return float(100.0 * (1.0 - np.linalg.norm(x - x_hat) / den))


# -- frequency-domain fit ---------------------------------------------------------------

def _check_order(n_poles: int, n_zeros: int, n_lines: int) -> None:
    if n_poles < 1 or n_zeros < 0:
        raise ValueError("need n_poles >= 1 and n_zeros >= 0")
    if n_zeros > n_poles:
        raise ValueError(f"improper model: {n_zeros} zeros > {n_poles} poles")
    n_par = n_poles + n_zeros + 1
    if n_par > 2 * n_lines - 1:
        raise ValueError(f"order too high: {_plural(n_poles, 'pole')} + "
                         f"{_plural(n_zeros, 'zero')} need {n_par} parameters, the data has "
                         f"{_plural(n_lines, 'excited line')}")


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


def _poly_s(coef_scaled: np.ndarray, w_ref: float) -> np.ndarray:
    """Ascending coefficients in s' = s / w_ref -> descending coefficients in s."""
    c = np.asarray(coef_scaled, float) / w_ref ** np.arange(len(coef_scaled))
    return c[::-1].copy()


def fit_tf_frequency(w: np.ndarray, g: np.ndarray, n_poles: int, n_zeros: int,
                     weights: np.ndarray | None = None, n_iter: int = 15,
                     w_ref: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Continuous TF num/den (descending powers, den monic) fitted to FRF data g(jw).

    Levy's linearised least squares, then `n_iter` Sanathanan-Koerner iterations (each divides
    the equation error by the previous denominator, converging to the output error). s is
    normalised by w_ref (default: geometric mean of the band) for conditioning. weights default
    to 1 / |g| (relative error, suited to FRFs spanning decades). Units follow g (e.g. m/V).
    """
    w = np.asarray(w, float).ravel()
    g = np.asarray(g, complex).ravel()
    if w.shape != g.shape or not (np.all(np.isfinite(w)) and np.all(np.isfinite(g))):
        raise ValueError("w and g must be finite arrays of the same length")
    if np.any(w <= 0):
        raise ValueError("frequencies must be positive")
    _check_order(n_poles, n_zeros, len(w))
    wt = 1.0 / np.maximum(np.abs(g), 1e-300) if weights is None else np.asarray(weights, float)
    if wt.shape != w.shape or np.any(wt < 0) or not np.all(np.isfinite(wt)):
        raise ValueError("weights must be finite, >= 0 and one per line")
    if w_ref is None:
        w_ref = float(np.sqrt(w.min() * w.max()))
    s = 1j * w / w_ref
    vb = s[:, None] ** np.arange(n_zeros + 1)[None, :]
    va = s[:, None] ** np.arange(n_poles)[None, :]
    a_prev = np.ones_like(s)
    a = np.zeros(n_poles)
    b = np.zeros(n_zeros + 1)
    for _ in range(n_iter + 1):
        f = wt / a_prev
        m = np.hstack([vb * f[:, None], -va * (g * f)[:, None]])
        rhs = g * f * s ** n_poles
        mr = np.vstack([m.real, m.imag])
        rr = np.concatenate([rhs.real, rhs.imag])
        scale = np.linalg.norm(mr, axis=0)
        scale[scale == 0] = 1.0
        x = np.linalg.lstsq(mr / scale, rr, rcond=None)[0] / scale
        b, a = x[:n_zeros + 1], x[n_zeros + 1:]
        a_prev = va @ a + s ** n_poles
    num = _poly_s(b, w_ref)
    den = _poly_s(np.append(a, 1.0), w_ref)
    return num / den[0], den / den[0]


# -- exact ZOH simulation and the output-error refinement ---------------------------------

def _upper(poles: np.ndarray) -> np.ndarray:
    """One pole per conjugate pair (Im >= 0), near-real poles snapped to the real axis, and
    (nearly) repeated poles nudged apart so the partial-fraction form exists."""
    p = np.asarray(poles, complex).ravel()
    tol = 1e-12 * np.maximum(np.abs(p), 1.0)
    real = np.sort(p[np.abs(p.imag) <= tol].real)
    cplx = p[p.imag > tol]
    if len(real) + 2 * len(cplx) != len(p):
        raise ValueError("complex poles must come in conjugate pairs")
    out = np.concatenate([real + 0j, cplx])
    for i in range(1, len(out)):
        for j in range(i):
            if abs(out[i] - out[j]) < 1e-7 * max(abs(out[i]), abs(out[j]), 1e-12):
                out[i] *= 1.0 + 1e-7 * (i + 1)
    return out


def _mode_states(u: np.ndarray, p_up: np.ndarray, dt: float) -> list[np.ndarray]:
    """Exact ZOH state of each mode x' = p x + u from rest: x_{k+1} = e^{pT} x_k + beta u_k
    (beta = (e^{pT} - 1) / p), so y_k uses u_0..u_{k-1}. Complex modes are complex
    first-order recursions (well-conditioned however slow or fast the pole)."""
    out = []
    for pj in p_up:
        lam = np.exp(pj * dt)
        beta = np.expm1(pj * dt) / pj if pj != 0 else dt + 0j
        if pj.imag == 0:
            out.append(scipy.signal.lfilter([0.0, beta.real], [1.0, -lam.real], u))
        else:
            out.append(scipy.signal.lfilter([0.0, beta], [1.0, -lam], u.astype(complex)))
    return out


def _basis(u: np.ndarray, poles: np.ndarray, n_zeros: int, w_ref: float, dt: float,
           free: bool) -> np.ndarray:
    """Columns: responses from rest of (s/w_ref)^i / den(s) (den monic with these poles),
    i = 0..n_zeros, then (if free) the free responses of the modes (real and imaginary)."""
    p = _upper(poles)
    full = np.concatenate([p, p[p.imag > 0].conj()])
    res = [1.0 / np.prod(pj - np.delete(full, j)) for j, pj in enumerate(p)]
    states = _mode_states(u, p, dt)
    cols = []
    for i in range(n_zeros + 1):
        col = np.zeros(len(u))
        for pj, rj, xj in zip(p, res, states):
            c = rj * (pj / w_ref) ** i
            col += (c.real * xj) if pj.imag == 0 else 2.0 * (c * xj).real
        cols.append(col)
    if free:
        k = np.arange(len(u))
        for pj in p:
            z = np.exp(pj * dt) ** k
            cols.append(z.real)
            if pj.imag != 0:
                cols.append(z.imag)
    return np.column_stack(cols)


def simulate_zoh(num: ArrayLike, den: ArrayLike, u: np.ndarray,
                 rate_hz: float) -> np.ndarray:
    """Output (m) of num/den (m/V) driven by u (V) held over each tick, from rest.

    Exact ZOH; y_k depends on u_0..u_{k-1} (the plant convention of mill_plant.sim). Each mode
    is a first-order (complex for a pair) recursion, well-conditioned for stiff and
    near-integrating poles.
    """
    num = np.trim_zeros(np.asarray(num, float), "f")
    den = np.trim_zeros(np.asarray(den, float), "f")
    if len(num) >= len(den):
        raise ValueError("the model must be strictly proper")
    u = np.asarray(u, float).ravel()
    if len(num) == 0:
        return np.zeros(len(u))
    poles = np.roots(den)
    w_ref = 1.0
    phi = _basis(u, poles, len(num) - 1, w_ref, 1.0 / rate_hz, False)
    return phi @ (num[::-1] / den[0])


@dataclass(frozen=True)
class _DenParam:
    """Stable denominator: product of s^2 + e^t1 s + e^t2 (and one s + e^t0 if odd)."""

    n_poles: int

    @staticmethod
    def from_poles(poles: np.ndarray, floor: float) -> np.ndarray:
        p = np.asarray(poles, complex)
        p = -np.abs(p.real) + 1j * p.imag  # reflect into the left half-plane
        p = np.where(np.abs(p.real) < floor, -floor + 1j * p.imag, p)
        is_real = np.abs(p.imag) <= 1e-12 * np.abs(p)
        cplx = sorted(p[~is_real & (p.imag > 0)], key=abs)
        real = sorted(p[is_real].real, key=abs)
        single = [np.log(-real.pop(-1))] if len(real) % 2 else []  # the fastest real pole
        theta: list[float] = []
        for q in cplx:
            theta += [np.log(-2 * q.real), np.log(abs(q) ** 2)]
        for i in range(0, len(real), 2):  # adjacent real poles share a section
            theta += [np.log(-(real[i] + real[i + 1])), np.log(real[i] * real[i + 1])]
        return np.array(theta + single)

    def poles(self, theta: np.ndarray) -> np.ndarray:
        out = []
        n2 = self.n_poles // 2
        for i in range(n2):
            a1, a0 = np.exp(theta[2 * i]), np.exp(theta[2 * i + 1])
            disc = a1 * a1 - 4 * a0
            if disc >= 0:
                q = -0.5 * (a1 + np.sqrt(disc))
                out += [q + 0j, a0 / q + 0j]
            else:
                out += [complex(-a1 / 2, np.sqrt(-disc) / 2), complex(-a1 / 2, -np.sqrt(-disc) / 2)]
        if self.n_poles % 2:
            out.append(-np.exp(theta[-1]) + 0j)
        return np.array(out)


class TimeFit(NamedTuple):
    """Result of `refine_time_domain` (m/V; rad/s; m)."""

    num: np.ndarray
    den: np.ndarray
    poles: np.ndarray
    zeros: np.ndarray
    pole_sigma: np.ndarray  # 1-sigma of (Re, Im) as a complex number, rad/s
    zero_sigma: np.ndarray
    offset_m: float  # encoder offset of the (first) segment, m
    y_sim: np.ndarray  # model output over the record (segments concatenated), with offsets, m
    residual_rms_m: float
    nfev: int
    offsets_m: tuple[float, ...] = ()  # one per segment


def _roots_matched(c: np.ndarray, ref: np.ndarray) -> np.ndarray:
    r = np.roots(c) if len(c) > 1 else np.zeros(0, complex)
    out = np.zeros(len(ref), complex)
    left = list(r)
    for i, q in enumerate(ref):
        j = int(np.argmin([abs(v - q) for v in left]))
        out[i] = left.pop(j)
    return out


def refine_time_domain(num: ArrayLike, den: ArrayLike, u: Signal, y: Signal,
                       rate_hz: float, initial_state: str = "rest",
                       w_ref: float | None = None, max_nfev: int = 400) -> TimeFit:
    """Output-error refinement: min ||y - y_sim|| over a stable model, y_sim the exact ZOH
    response to the measured input u (V) from the record's start, plus an output offset (m).

    Parametrisation: the denominator as a product of second-order sections s^2 + e^t1 s + e^t2
    (one first-order s + e^t0 if the order is odd), stable for any parameters, with real or
    complex poles; the numerator coefficients (in s / w_ref) and the offset enter linearly and
    are eliminated (variable projection), so the search runs over the n_poles log-coefficients
    only. initial_state 'rest' (the experiment starts at rest, zero state: the known initial
    condition that makes the slow poles' transient exact) or 'free' (the initial modal state is
    also estimated, for records that do not start at rest). u and y may also be sequences of
    segments (separate experiments, each from its own start, each with its own offset).
    Uncertainties: 1-sigma from the Jacobian, cov = s^2 (J'J)^-1, propagated to poles and
    zeros by finite differences.
    """
    segs = _segments(u, y)
    u = np.concatenate([a for a, _ in segs])
    y = np.concatenate([b for _, b in segs])
    if initial_state not in ("rest", "free"):
        raise ValueError(f"initial_state must be 'rest' or 'free', got {initial_state!r}")
    num = np.trim_zeros(np.asarray(num, float), "f")
    den = np.trim_zeros(np.asarray(den, float), "f")
    n_poles, n_zeros = len(den) - 1, len(num) - 1
    _check_order(n_poles, n_zeros, 10 ** 9)
    dt = 1.0 / rate_hz
    p0 = np.roots(den)
    floor = 1e-3 * max(np.min(np.abs(p0)), 1e-9) if len(p0) else 1e-6
    if w_ref is None:
        w_ref = float(np.sqrt(max(np.min(np.abs(p0)), 1e-3) * max(np.max(np.abs(p0)), 1e-3)))
    par = _DenParam(n_poles)
    theta0 = par.from_poles(p0, floor)
    free = initial_state == "free"
    ys = float(np.std(y)) or 1.0
    n_num = n_zeros + 1

    n_seg = len(segs)
    edges = np.cumsum([0] + [len(a) for a, _ in segs])

    def design(theta: np.ndarray) -> np.ndarray:
        # [shared numerator columns | per-segment initial-state columns | per-segment offsets]
        poles = par.poles(theta)
        parts = [_basis(a, poles, n_zeros, w_ref, dt, free) for a, _ in segs]
        n_free = parts[0].shape[1] - n_num
        phi = np.zeros((len(u), n_num + n_seg * (n_free + 1)))
        for i, part in enumerate(parts):
            rows = slice(edges[i], edges[i + 1])
            phi[rows, :n_num] = part[:, :n_num]
            phi[rows, n_num + i * n_free:n_num + (i + 1) * n_free] = part[:, n_num:]
            phi[rows, phi.shape[1] - n_seg + i] = 1.0
        return phi

    def solve(phi: np.ndarray) -> np.ndarray:
        sc = np.linalg.norm(phi, axis=0)
        sc[sc == 0] = 1.0
        return np.linalg.lstsq(phi / sc, y, rcond=None)[0] / sc

    def resid(theta: np.ndarray) -> np.ndarray:
        phi = design(theta)
        return (y - phi @ solve(phi)) / ys

    sol = scipy.optimize.least_squares(resid, theta0, method="lm", x_scale="jac",
                                       xtol=1e-14, ftol=1e-14, gtol=1e-14, max_nfev=max_nfev)
    theta = sol.x
    phi = design(theta)
    beta = solve(phi)
    r = y - phi @ beta
    poles = par.poles(theta)
    b_desc = _poly_s(beta[:n_num], w_ref)  # num(s) / den(s) with den monic
    den_s = np.real(np.poly(poles))
    zeros = np.roots(b_desc) if n_zeros else np.zeros(0, complex)

    # Jacobian of the full model output w.r.t. (theta, linear parameters).
    cols = []
    for i in range(len(theta)):
        h = 1e-6 * max(1.0, abs(theta[i]))
        tp, tm = theta.copy(), theta.copy()
        tp[i] += h
        tm[i] -= h
        cols.append((design(tp) @ beta - design(tm) @ beta) / (2 * h))
    jac = np.column_stack(cols + [phi])
    dof = max(len(y) - jac.shape[1], 1)
    s2 = float(r @ r) / dof
    jsc = np.linalg.norm(jac, axis=0)
    jsc[jsc == 0] = 1.0
    cov = np.linalg.pinv((jac / jsc).T @ (jac / jsc)) / np.outer(jsc, jsc) * s2

    def roots_of(x: np.ndarray) -> np.ndarray:
        th, bb = x[:len(theta)], x[len(theta):len(theta) + n_num]
        pz = par.poles(th)
        pz = pz[[int(np.argmin(np.abs(pz - q))) for q in poles]]
        zz = _roots_matched(_poly_s(bb, w_ref), zeros) if n_zeros else np.zeros(0, complex)
        v = np.concatenate([pz, zz])
        return np.concatenate([v.real, v.imag])

    x0 = np.concatenate([theta, beta])
    base = roots_of(x0)
    dj = np.zeros((len(base), len(x0)))
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    for i in range(len(theta) + n_num):
        h = 1e-4 * sd[i] if sd[i] > 0 else 1e-8 * max(1.0, abs(x0[i]))
        xp = x0.copy()
        xp[i] += h
        dj[:, i] = (roots_of(xp) - base) / h
    vcov = dj @ cov @ dj.T
    sig = np.sqrt(np.maximum(np.diag(vcov), 0.0))
    m = len(base) // 2
    sig_c = sig[:m] + 1j * sig[m:]
    offsets = tuple(float(v) for v in beta[len(beta) - n_seg:])
    return TimeFit(b_desc, den_s, poles, zeros, sig_c[:n_poles], sig_c[n_poles:],
                   offsets[0], phi @ beta, float(np.sqrt(np.mean(r * r))), sol.nfev, offsets)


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
        """Record of an experiment (or of repeated runs) with a mill_plant.excitation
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
        """Numerator in um/V (the thesis's units)."""
        return self.num * 1e6

    @property
    def den_um(self) -> np.ndarray:
        return self.den.copy()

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
    up = np.vstack([q.u_periods for q in parts])
    yp = np.vstack([q.y_periods for q in parts])
    r = len(up)
    return PeriodicAverage(up.mean(0), yp.mean(0), up.std(0, ddof=1) / np.sqrt(r),
                           yp.std(0, ddof=1) / np.sqrt(r), up, yp)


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
             initial_state: str = "rest") -> IdentResult:
    """Identify num/den (m/V) from a periodic record (u in V, y in m, from rest at tick 0).

    u and y may be sequences of segments (repeated runs, each from rest; see Record).
    `verify`: a Record with the same frequencies (or (u, y) with the identification record's
    period, repetitions and harmonics); its fits use the identified model with only the
    encoder offset (per segment) re-estimated.
    """
    rec = Record(u, y, int(period_ticks), None if repetitions is None else int(repetitions),
                 int(transient_periods), tuple(int(h) for h in harmonics))
    segs = _segments(rec.u, rec.y)
    _check_order(n_poles, n_zeros, len(rec.harmonics))
    avg, frf = _frf_of(segs, rec)
    dt = 1.0 / rate_hz
    w = 2.0 * np.pi * np.asarray(rec.harmonics, float) * rate_hz / rec.period_ticks
    # The sampled FRF of a ZOH-driven strictly proper plant is about G(jw) e^{-jwT/2}.
    num0, den0 = fit_tf_frequency(w, frf.g * np.exp(0.5j * w * dt), n_poles, n_zeros)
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
        vsegs = _segments(vrec.u, vrec.y)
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
