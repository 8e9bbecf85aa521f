"""Identification, step 3: output-error refinement of a model in the time domain.

min ||y - y_sim|| over a stable model, y_sim the exact ZOH response (`ident_zoh`) to the
measured input from the record's start, plus an output offset per segment. The problem is
separable: the denominator enters nonlinearly (a stable parametrisation, `StableDenominator`),
the numerator coefficients, initial states and offsets linearly; the linear part is
eliminated (variable projection, `SeparableModel`), so Levenberg-Marquardt searches over the
denominator's n_poles log-coefficients only. 1-sigma uncertainties of poles and zeros come
from the Jacobian (cov = s^2 (J'J)^-1), propagated by finite differences.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import scipy.optimize
from numpy.typing import ArrayLike

from mill_plant.ident_frf import Signal, as_segments
from mill_plant.ident_levy import check_order, descending_in_s
from mill_plant.ident_zoh import response_basis

__all__ = ["StableDenominator", "SeparableModel", "TimeFit", "match_roots",
           "refine_time_domain"]

# Tolerances of the Levenberg-Marquardt search (step, cost and gradient, relative): tight,
# the residuals are smooth and the search is over a few log-coefficients.
LSQ_TOL = 1e-14
# A pole with |Im| <= REAL_RTOL |p| is real (for pairing the denominator's sections).
REAL_RTOL = 1e-12
# Slowest pole magnitude the parametrisation starts from, relative to the starting model's
# slowest pole (a pole at 0 has no logarithm): rad/s.
POLE_FLOOR_RTOL = 1e-3
# The scaled residual of a denominator whose response is not finite (poles driven to
# overflow): far above any model's, so the search steps back.
NONFINITE_RESIDUAL = 1e6
# Central-difference step of the model output in theta, relative to max(1, |theta_i|).
JACOBIAN_STEP_RTOL = 1e-6
# Forward-difference step of the roots in a parameter: this fraction of its 1-sigma, or
# (no sigma) ROOT_STEP_RTOL relative to max(1, |x_i|).
ROOT_STEP_SIGMAS = 1e-4
ROOT_STEP_RTOL = 1e-8


@dataclass(frozen=True)
class StableDenominator:
    """Stable monic denominator of degree n_poles: the product of s^2 + e^t1 s + e^t2 (and
    one s + e^t0 if the degree is odd), stable for any parameters theta, real or complex
    poles alike."""

    n_poles: int

    @staticmethod
    def from_poles(poles: np.ndarray, floor: float) -> np.ndarray:
        """theta of the nearest stable denominator: poles reflected into the left half-plane,
        none slower than `floor` (rad/s)."""
        p = np.asarray(poles, complex)
        p = -np.abs(p.real) + 1j * p.imag  # reflect into the left half-plane
        p = np.where(np.abs(p.real) < floor, -floor + 1j * p.imag, p)
        is_real = np.abs(p.imag) <= REAL_RTOL * np.abs(p)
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
        """The poles (rad/s) of the denominator with parameters theta."""
        out = []
        n2 = self.n_poles // 2
        for i in range(n2):
            a1, a0 = np.exp(theta[2 * i]), np.exp(theta[2 * i + 1])
            disc = a1 * a1 - 4 * a0
            if disc >= 0:
                q = -0.5 * (a1 + np.sqrt(disc))  # the root without cancellation; a0/q the other
                out += [q + 0j, a0 / q + 0j]
            else:
                out += [complex(-a1 / 2, np.sqrt(-disc) / 2), complex(-a1 / 2, -np.sqrt(-disc) / 2)]
        if self.n_poles % 2:
            out.append(-np.exp(theta[-1]) + 0j)
        return np.array(out)


class SeparableModel:
    """y = Phi(theta) beta over all segments: theta the denominator's parameters; beta the
    numerator coefficients in s / w_ref (shared), then each segment's initial modal state
    (if `free`) and each segment's output offset (m)."""

    def __init__(self, segments: list[tuple[np.ndarray, np.ndarray]],
                 denominator: StableDenominator, n_zeros: int, w_ref: float, dt: float,
                 free: bool) -> None:
        self.segments = segments
        self.u = np.concatenate([a for a, _ in segments])
        self.y = np.concatenate([b for _, b in segments])
        self.denominator = denominator
        self.n_num = n_zeros + 1
        self.n_zeros = n_zeros
        self.w_ref = w_ref
        self.dt = dt
        self.free = free
        self.edges = np.cumsum([0] + [len(a) for a, _ in segments])
        self.y_scale = float(np.std(self.y)) or 1.0  # m: residuals are scaled by it

    def design(self, theta: np.ndarray) -> np.ndarray:
        """Phi: [shared numerator columns | per-segment initial states | per-segment offsets]."""
        poles = self.denominator.poles(theta)
        n_num, n_seg = self.n_num, len(self.segments)
        parts = [response_basis(a, poles, self.n_zeros, self.w_ref, self.dt, self.free)
                 for a, _ in self.segments]
        n_free = parts[0].shape[1] - n_num
        phi = np.zeros((len(self.u), n_num + n_seg * (n_free + 1)))
        for i, part in enumerate(parts):
            rows = slice(self.edges[i], self.edges[i + 1])
            phi[rows, :n_num] = part[:, :n_num]
            phi[rows, n_num + i * n_free:n_num + (i + 1) * n_free] = part[:, n_num:]
            phi[rows, phi.shape[1] - n_seg + i] = 1.0
        return phi

    def linear_part(self, phi: np.ndarray) -> np.ndarray:
        """beta minimising ||y - phi beta|| (columns scaled for conditioning)."""
        sc = np.linalg.norm(phi, axis=0)
        sc[sc == 0] = 1.0
        return np.linalg.lstsq(phi / sc, self.y, rcond=None)[0] / sc

    def residuals(self, theta: np.ndarray) -> np.ndarray:
        """Scaled output error of the best linear part for theta (the variable projection);
        NONFINITE_RESIDUAL everywhere where theta's response is not finite (a non-finite
        matrix never reaches LAPACK, which would print to stdout)."""
        with np.errstate(all="ignore"):
            phi = self.design(theta)
        if not np.all(np.isfinite(phi)):
            return np.full(len(self.y), NONFINITE_RESIDUAL)
        return (self.y - phi @ self.linear_part(phi)) / self.y_scale

    def roots(self, theta: np.ndarray, beta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Poles and zeros (rad/s) of the model (theta, beta)."""
        zeros = (np.roots(descending_in_s(beta[:self.n_num], self.w_ref)) if self.n_zeros
                 else np.zeros(0, complex))
        return self.denominator.poles(theta), zeros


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


def match_roots(roots: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """`roots` reordered so that out[i] is the one paired with ref[i]: the one-to-one pairing
    of least total distance (never two references to one root). A reference left without a
    root (fewer roots) gets NaN."""
    roots = np.asarray(roots, complex).ravel()
    ref = np.asarray(ref, complex).ravel()
    out = np.full(len(ref), complex(np.nan, np.nan))
    if len(roots) and len(ref):
        rows, cols = scipy.optimize.linear_sum_assignment(np.abs(ref[:, None] - roots[None, :]))
        out[rows] = roots[cols]
    return out


def _parameter_covariance(model: SeparableModel, theta: np.ndarray, beta: np.ndarray,
                          residual: np.ndarray) -> np.ndarray:
    """cov of (theta, beta) = s^2 (J'J)^-1, J the Jacobian of the model output (columns
    scaled for the inverse)."""
    cols = []
    for i in range(len(theta)):
        h = JACOBIAN_STEP_RTOL * max(1.0, abs(theta[i]))
        tp, tm = theta.copy(), theta.copy()
        tp[i] += h
        tm[i] -= h
        cols.append((model.design(tp) @ beta - model.design(tm) @ beta) / (2 * h))
    jac = np.column_stack(cols + [model.design(theta)])
    dof = max(len(residual) - jac.shape[1], 1)
    s2 = float(residual @ residual) / dof
    jsc = np.linalg.norm(jac, axis=0)
    jsc[jsc == 0] = 1.0
    return np.linalg.pinv((jac / jsc).T @ (jac / jsc)) / np.outer(jsc, jsc) * s2


def _root_sigmas(model: SeparableModel, theta: np.ndarray, beta: np.ndarray,
                 residual: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """1-sigma of the poles and zeros, (Re, Im) packed as complex numbers (rad/s).

    The roots of a perturbed model are paired one-to-one with the fitted ones
    (`match_roots`) before differencing.
    """
    cov = _parameter_covariance(model, theta, beta, residual)
    poles, zeros = model.roots(theta, beta)
    n_theta = len(theta)

    def stacked(x: np.ndarray) -> np.ndarray:
        p, z = model.roots(x[:n_theta], x[n_theta:])
        v = np.concatenate([match_roots(p, poles), match_roots(z, zeros)])
        return np.concatenate([v.real, v.imag])

    x0 = np.concatenate([theta, beta])
    base = stacked(x0)
    dj = np.zeros((len(base), len(x0)))
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    for i in range(n_theta + model.n_num):  # offsets and initial states move no root
        h = ROOT_STEP_SIGMAS * sd[i] if sd[i] > 0 else ROOT_STEP_RTOL * max(1.0, abs(x0[i]))
        xp = x0.copy()
        xp[i] += h
        dj[:, i] = (stacked(xp) - base) / h
    sig = np.sqrt(np.maximum(np.diag(dj @ cov @ dj.T), 0.0))
    m = len(base) // 2
    sig_c = sig[:m] + 1j * sig[m:]
    return sig_c[:len(poles)], sig_c[len(poles):]


def refine_time_domain(num: ArrayLike, den: ArrayLike, u: Signal, y: Signal,
                       rate_hz: float, initial_state: str = "rest",
                       w_ref: float | None = None, max_nfev: int = 400) -> TimeFit:
    """Output-error refinement of num/den (m/V, descending powers of s) on the record
    u (V), y (m) at rate_hz, from the record's start, with an output offset (m) per segment.

    initial_state 'rest' (the experiment starts at rest, zero state: the known initial
    condition that makes the slow poles' transient exact) or 'free' (the initial modal state is
    also estimated, for records that do not start at rest). u and y may also be sequences of
    segments (separate experiments, each from its own start, each with its own offset).
    w_ref (rad/s) normalises s in the numerator (default: geometric mean of the poles).
    """
    segs = as_segments(u, y)
    if initial_state not in ("rest", "free"):
        raise ValueError(f"initial_state must be 'rest' or 'free', got {initial_state!r}")
    num = np.trim_zeros(np.asarray(num, float), "f")
    den = np.trim_zeros(np.asarray(den, float), "f")
    n_poles, n_zeros = len(den) - 1, len(num) - 1
    check_order(n_poles, n_zeros, 10 ** 9)
    p0 = np.roots(den)
    floor = POLE_FLOOR_RTOL * max(np.min(np.abs(p0)), 1e-9) if len(p0) else 1e-6
    if w_ref is None:
        w_ref = float(np.sqrt(max(np.min(np.abs(p0)), 1e-3) * max(np.max(np.abs(p0)), 1e-3)))
    denominator = StableDenominator(n_poles)
    model = SeparableModel(segs, denominator, n_zeros, w_ref, 1.0 / rate_hz,
                           initial_state == "free")
    theta0 = denominator.from_poles(p0, floor)
    sol = scipy.optimize.least_squares(
        model.residuals, theta0, method="lm", x_scale="jac",
        xtol=LSQ_TOL, ftol=LSQ_TOL, gtol=LSQ_TOL, max_nfev=max_nfev)
    theta = sol.x
    with np.errstate(all="ignore"):
        phi = model.design(theta)
        finite = bool(np.all(np.isfinite(phi)))
        if finite:
            beta = model.linear_part(phi)
            poles, zeros = model.roots(theta, beta)
            finite = bool(np.all(np.isfinite(poles)) and np.all(np.isfinite(zeros)))
    if not finite:  # the search ran off (a pole driven to overflow): the start stands
        theta = theta0
        phi = model.design(theta)
        beta = model.linear_part(phi)
        poles, zeros = model.roots(theta, beta)
    r = model.y - phi @ beta
    pole_sigma, zero_sigma = _root_sigmas(model, theta, beta, r)
    offsets = tuple(float(v) for v in beta[len(beta) - len(segs):])
    return TimeFit(descending_in_s(beta[:model.n_num], w_ref), np.real(np.poly(poles)), poles,
                   zeros, pole_sigma, zero_sigma, offsets[0], phi @ beta,
                   float(np.sqrt(np.mean(r * r))), sol.nfev, offsets)
