"""Model-inverse feedforward: the command that makes the axis model follow the setpoint.

For an axis model G(s) = num(s)/den(s) (m/V, minimum phase: every zero in the left half
plane) the inverse den/num is improper by the relative degree n - m (1 or 2 here). Polynomial
division splits it into a polynomial part, applied to the setpoint's position, velocity and
acceleration (which the Setpoint message carries), and a strictly proper remainder
rem(s)/num(s) run as a filter on the position, stable because the zeros are:

    u_ff = q0 r + q1 r' + q2 r'' + rem(s)/num(s) r        (V; r in m, r' m/s, r'' m/s^2)

The zero-order hold delays the command's effect by half a period on average, so the inverse
is evaluated at t_k + T/2 (position and velocity extrapolated with the acceleration, the
acceleration with the jerk of the last period, a backward difference). The remainder filter
is discretised exactly for an input that is quadratic over the period (the setpoint's own
shape between jerk changes): its state moves from t_k + T/2 to t_k+1 + T/2 with the
position, velocity and acceleration of the setpoint.

Only as good as the model: a plant whose gain or poles differ leaves a tracking error that
the feedback has to remove.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["ModelInverseFeedforward", "feedforward_model"]

# Coefficients below this fraction of the largest one are rounding residue of the division.
_REMAINDER_RTOL = 1e-12


# A pole pair with a damping ratio below this is a structural mode (see feedforward_model).
MODE_DAMPING = 0.2
MAX_RELATIVE_DEGREE = 2


def feedforward_model(num: ArrayLike, den: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """The model the feedforward inverts: num/den (descending) with its lightly damped pole
    pairs (damping ratio below MODE_DAMPING; structural modes) dropped, the fastest first and
    their DC gain kept, while the relative degree is above MAX_RELATIVE_DEGREE (the setpoint
    carries no jerk). The inverse then follows the rigid body below the modes; a model
    without such pairs comes back unchanged."""
    num_a = np.trim_zeros(np.asarray(num, float), "f")
    den_a = np.trim_zeros(np.asarray(den, float), "f")
    poles = list(np.roots(den_a)) if len(den_a) > 1 else []
    lead = float(den_a[0]) if len(den_a) else 0.0
    while len(poles) - (len(num_a) - 1) > MAX_RELATIVE_DEGREE:
        modes = [p for p in poles if p.imag > 0 and -p.real / abs(p) < MODE_DAMPING]
        if not modes:
            break
        m = max(modes, key=abs)
        i = poles.index(m)
        j = min((k for k in range(len(poles)) if k != i), key=lambda k: abs(poles[k] - np.conj(m)))
        poles = [p for k, p in enumerate(poles) if k not in (i, j)]
        lead *= abs(m) ** 2  # (s - m)(s - m*) at s = 0
    if len(poles) == len(den_a) - 1:
        return num_a, den_a
    return num_a, np.real(np.poly(poles)) * lead


class ModelInverseFeedforward:
    """u_ff (V) of one axis from the setpoint's position, velocity, acceleration (SI)."""

    __slots__ = ("q", "_poles", "_residues", "_phi", "_gamma", "_w", "half_t", "dt", "_a_prev")

    def __init__(self, num: ArrayLike, den: ArrayLike, rate_hz: float) -> None:
        num_a = np.trim_zeros(np.asarray(num, float), "f")
        den_a = np.trim_zeros(np.asarray(den, float), "f")
        if len(num_a) == 0 or len(den_a) == 0:
            raise ValueError("feedforward: the axis model needs a non-zero num and den")
        rel = len(den_a) - len(num_a)
        if rel < 0:
            raise ValueError("feedforward: the axis model is improper")
        if rel > 2:
            raise ValueError(f"feedforward: relative degree {rel} > 2 needs the setpoint's "
                             "jerk, which the Setpoint message does not carry")
        zeros = np.roots(num_a) if len(num_a) > 1 else np.zeros(0)
        if np.any(zeros.real >= 0):
            raise ValueError("feedforward: the axis model has a zero in the right half plane "
                             "(non-minimum phase): its inverse is unstable")
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"feedforward: rate_hz must be positive, got {rate_hz}")
        quot, rem = np.polydiv(den_a, num_a)
        q = list(quot[::-1]) + [0.0] * (3 - len(quot))  # ascending: q0, q1, q2
        self.q = (float(q[0]), float(q[1]), float(q[2]))
        rem = np.where(np.abs(rem) <= _REMAINDER_RTOL * np.max(np.abs(den_a)), 0.0, rem)
        self.dt = 1.0 / rate_hz
        self.half_t = 0.5 * self.dt
        # remainder rem/num as a sum of first-order modes (simple real zeros only here)
        self._poles: tuple[float, ...] = ()
        self._residues: tuple[float, ...] = ()
        if len(zeros) and np.any(rem != 0.0):
            if np.any(np.abs(zeros.imag) > 0) or len(set(zeros.real.round(12))) < len(zeros):
                raise ValueError("feedforward: only simple real model zeros are supported")
            lead = num_a[0]
            res = [float(np.polyval(rem, z) / (lead * np.prod([z - o for o in zeros if o != z])))
                   for z in zeros.real]
            self._poles = tuple(float(z) for z in zeros.real)
            self._residues = tuple(res)
        self._phi = tuple(math.exp(p * self.dt) for p in self._poles)
        self._gamma = tuple(_quadratic_input_gains(p, self.dt) for p in self._poles)
        self._w = [0.0] * len(self._poles)
        self._a_prev = 0.0

    def reset(self) -> None:
        """Zero the remainder filter (and the acceleration of the previous tick)."""
        self._w = [0.0] * len(self._poles)
        self._a_prev = 0.0

    def step(self, position: float, velocity: float, acceleration: float) -> float:
        """The feedforward command (V) of this tick; advances the remainder filter."""
        h = self.half_t
        # the jerk of the last period (backward difference): the acceleration at t_k + T/2
        a = acceleration + 0.5 * (acceleration - self._a_prev)
        self._a_prev = acceleration
        p = position + velocity * h + 0.5 * acceleration * h * h
        v = velocity + acceleration * h
        q0, q1, q2 = self.q
        u = q0 * p + q1 * v + q2 * a
        w = self._w
        for i in range(len(w)):
            u += self._residues[i] * w[i]
            g0, g1, g2 = self._gamma[i]
            w[i] = self._phi[i] * w[i] + g0 * p + g1 * v + g2 * acceleration
        return u

    def dc_volts(self, position: float) -> float:
        """The steady-state feedforward of a constant setpoint: position / G(0) (V)."""
        g = sum(r / -pl for r, pl in zip(self._residues, self._poles))
        return (self.q[0] + g) * position


def _quadratic_input_gains(pole: float, dt: float) -> tuple[float, float, float]:
    """(g0, g1, g2): w(T) = e^{pole T} w(0) + g0 r + g1 r' + g2 r'' for w' = pole w + r(t),
    r quadratic over [0, T] with value r, slope r' and curvature r'' at t = 0 (exact)."""
    import scipy.linalg  # here only: importing the controllers needs no scipy

    m = np.zeros((4, 4))
    m[0, 0], m[0, 1], m[1, 2], m[2, 3] = pole, 1.0, 1.0, 1.0
    row = scipy.linalg.expm(m * dt)[0]
    return float(row[1]), float(row[2]), float(row[3])
