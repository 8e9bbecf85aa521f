"""The batch simulator's vectorised parts (`mill_sim.batch`): N samples of 3-axis
linear systems and control laws stepped as (3, N) numpy arrays, in the arithmetic order of
`mill_common.lti.Stepper` and the `mill_control` laws, so that each sample equals the
scalar loop bit for bit. Volts and metres as the laws they batch.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from mill_common.lti import ModalSystem
from mill_control.excited import Excited
from mill_control.hinf import LtiAxisController
from mill_control.internal_model import AdaptivePlugInController, PlugInController
from mill_control.pid import PidController
from mill_sim.batch_models import AdaptiveTerms, RotatingTerms, plug_in_terms

__all__ = ["LtiBank", "PidBank", "LtiLawBank", "law_bank", "clip", "pow_half"]


# --------------------------------------------------------------------------------------
# batched linear systems in Stepper arithmetic order
# --------------------------------------------------------------------------------------
class LtiBank:
    """Three SISO discrete systems per sample (x, y, z), all samples stepped at once.

    State-major layout: the state is (n, S) (n the padded total order of the three axes, S
    the samples), inputs and outputs are (3, S). Each state row and each output is a sum of
    terms coefficient * (state or input) evaluated left to right in the order the generated
    `Stepper` code uses (its columns in order, then the input; the output starts with D u),
    so the bits equal a per-sample Stepper's. Zero-padded terms add exactly nothing.
    """

    def __init__(self, systems: Sequence[Sequence[ModalSystem]]) -> None:
        s_count = len(systems)
        mats = [[sys_.to_ss() for sys_ in row] for row in systems]
        width = [max(m[j][0].shape[0] for m in mats) for j in range(3)]
        off = np.concatenate([[0], np.cumsum(width)]).astype(int)
        n = int(off[-1])
        self.n = n
        upd: list[list[list[tuple[float, int]]]] = []  # [sample][row] -> terms
        out: list[list[list[tuple[float, int]]]] = []  # [sample][axis] -> terms
        for m in mats:
            rows: list[list[tuple[float, int]]] = [[] for _ in range(n)]
            outs: list[list[tuple[float, int]]] = []
            for j, (a, b, c, d) in enumerate(m):
                o = int(off[j])
                for i in range(a.shape[0]):
                    rows[o + i] = ([(float(v), o + col) for col, v in enumerate(a[i]) if v != 0]
                                   + ([(float(b[i, 0]), n + j)] if b[i, 0] != 0 else []))
                outs.append([(float(d[0, 0]), n + j)]
                            + [(float(v), o + col) for col, v in enumerate(c[0]) if v != 0])
            upd.append(rows)
            out.append(outs)
        self._ucoef, self._usrc = _pack(upd, n)
        self._ocoef, self._osrc = _pack(out, 3)
        self.axis_of_row = np.repeat(np.arange(3), width)
        self.x = np.zeros((n, s_count))
        self._v = np.zeros((n + 3, s_count))

    def output(self, u: np.ndarray) -> np.ndarray:
        """y_k = C x_k + D u_k, (3, S)."""
        return self._terms(self._ocoef, self._osrc, u)

    def next_state(self, u: np.ndarray) -> np.ndarray:
        """x_{k+1} = A x_k + B u_k (not stored), (n, S)."""
        return self._terms(self._ucoef, self._usrc, u)

    def update(self, u: np.ndarray) -> None:
        self.x = self.next_state(u)

    def _terms(self, coef: np.ndarray, src: np.ndarray, u: np.ndarray) -> np.ndarray:
        v = self._v
        v[:self.n] = self.x
        v[self.n:] = u
        if src.ndim == 2:  # the same structure in every sample: row gathers
            t = coef * v[src]
        else:
            t = coef * np.take_along_axis(v, src.reshape(-1, src.shape[-1]), 0).reshape(
                coef.shape)
        acc = t[:, 0]
        for r in range(1, t.shape[1]):
            acc = acc + t[:, r]
        return acc


def _pack(terms: list[list[list[tuple[float, int]]]], rows: int
          ) -> tuple[np.ndarray, np.ndarray]:
    """Coefficients (rows, R, S) and sources ((rows, R) if shared, else (rows, R, S))."""
    s_count = len(terms)
    width = max(1, max(len(t) for per in terms for t in per))
    coef = np.zeros((rows, width, s_count))
    src = np.zeros((rows, width, s_count), dtype=np.intp)
    for s, per in enumerate(terms):
        for i, t in enumerate(per):
            for r, (k, j) in enumerate(t):
                coef[i, r, s] = k
                src[i, r, s] = j
    if np.all(src == src[:, :, :1]):
        return coef, src[:, :, 0].copy()
    return coef, src


def clip(u: np.ndarray, lim: np.ndarray) -> np.ndarray:
    """The cores' clamp: -lim if u < -lim else (lim if u > lim else u); NaN stays NaN."""
    return np.where(u < -lim, -lim, np.where(u > lim, lim, u))


# The libm `pow` behind Python's x ** 0.5 (the cores' |contour error|) is within 0.52 ulp
# of the square root: it can differ from the correctly rounded np.sqrt only where that lies
# within 0.02 ulp of a rounding midpoint. Closer to a midpoint than this (in ulp of the
# root), an element is recomputed with Python's pow.
_POW_HALF_MARGIN = 0.48


def pow_half(x: np.ndarray) -> np.ndarray:
    """x ** 0.5 elementwise with the bits of Python's float power (x >= 0; any shape).

    numpy's power is vectorised (SIMD) and differs from libm's pow in about 1 of 1000
    elements; np.sqrt is correctly rounded. So: the root, its distance from the exact root
    (an exact square by Dekker's split), and Python's pow where that is near a midpoint
    (about 4 % of the elements), at powers of two and outside the normal range. In
    cache-sized pieces (fresh temporaries of a whole run cost more than the arithmetic)."""
    flat_x = np.ascontiguousarray(x).reshape(-1)
    out = np.sqrt(flat_x)
    piece = 1 << 15
    with np.errstate(all="ignore"):
        for i in range(0, len(flat_x), piece):
            xs, s = flat_x[i:i + piece], out[i:i + piece]
            c = 134217729.0 * s  # 2^27 + 1
            hi = c - (c - s)
            lo = s - hi
            p = s * s
            exact = ((hi * hi - p) + 2.0 * hi * lo) + lo * lo  # s * s = p + exact
            frac = np.abs((p - xs) + exact) / (2.0 * s * np.spacing(s))
            check = ~((xs > 1e-290) & (xs < 1e290) & (frac <= _POW_HALF_MARGIN)
                      & (np.frexp(s)[0] != 0.5))
            idx = np.flatnonzero(check)
            s[idx] = [v ** 0.5 for v in xs[idx].tolist()]
    return out.reshape(np.shape(x))


# --------------------------------------------------------------------------------------
# batched control laws
# --------------------------------------------------------------------------------------
class PidBank:
    """`mill_control.pid.PidController` for (3, S) channels (rows: axes or CC components)."""

    def __init__(self, laws: Sequence[Sequence[PidController]]) -> None:
        def col(attr: str) -> np.ndarray:  # (3, S) from laws[s][j]
            return np.array([[float(getattr(p, attr)) for p in row] for row in laws]).T

        self.kp, self.ki_t, self.alpha, self.kd_n = (col(a) for a in
                                                     ("kp", "_ki_t", "_alpha", "_kd_n"))
        self.limit = col("limit")
        self.anti_windup = col("anti_windup").astype(bool)
        shape = self.kp.shape
        self.i = np.zeros(shape)
        self.d = np.zeros(shape)
        self.e_prev = np.zeros(shape)

    def step(self, error: np.ndarray, ff: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        i_new = self.i + self.ki_t * error
        d = self.alpha * (self.d + self.kd_n * (error - self.e_prev))
        raw = self.kp * error + i_new + d + ff
        lim = self.limit
        u = clip(raw, lim)
        sat = u != raw
        hold = sat & self.anti_windup & ((raw - u) * error > 0.0)
        if hold.any():
            i_new = np.where(hold, self.i, i_new)
            u = np.where(hold, clip(self.kp * error + i_new + d + ff, lim), u)
        self.i = i_new
        self.d = d
        self.e_prev = error
        return u, sat


class LtiLawBank:
    """`mill_control.hinf.LtiAxisController` and the plug-in internal model
    (`mill_control.internal_model.PlugInController`: K (1 + R), its resonators and
    integrators as `RotatingTerms`) for the three axes of S samples, mixed freely."""

    def __init__(self, laws: Sequence[Sequence[LtiAxisController | PlugInController]]) -> None:
        def table(f: Callable[[Any], Any]) -> np.ndarray:  # (3, S) from laws[s][j]
            return np.array([[f(law) for law in row] for row in laws]).T

        plug = table(lambda law: isinstance(law, PlugInController))
        self.bank = LtiBank([[law.controller if isinstance(law, PlugInController)
                              else law.discrete for law in row] for row in laws])
        self.limit = table(lambda law: law.limit_v)
        aw = table(lambda law: law.anti_windup)
        # the conditioning gain 1/D of each law; an LTI law's None = hold the state while
        # clamped (the plug-in conditions always, with 1/D = 0 for D = 0)
        self.d_inv = table(lambda law: law._d_inv if law._d_inv is not None else 0.0)
        self.correct = aw & (plug | table(lambda law: law._d_inv is not None))
        self.hold = aw & ~self.correct
        self._any_aw = bool(aw.any())
        self._any_hold = bool(self.hold.any())
        # the plug-in laws that fade their starting error in (K not conditioned): (3, S, N)
        n_fade = max((len(law.fade) for row in laws for law in row
                      if isinstance(law, PlugInController)), default=0)
        self.fade = np.zeros((3, len(laws), n_fade))
        for s_i, row in enumerate(laws):
            for j, law in enumerate(row):
                if isinstance(law, PlugInController) and law.fade:
                    self.fade[j, s_i, :len(law.fade)] = law.fade
        self._tick = 0
        self._e0 = np.zeros((3, len(laws)))
        self.resonators = None
        self.resonator_w = aw & plug  # the resonators see the clamp only with anti-windup
        self.adaptive: AdaptiveTerms | None = None
        if plug.any():
            self.resonators = RotatingTerms([[plug_in_terms(law._terms)
                                              if isinstance(law, PlugInController) else []
                                              for law in row] for row in laws])
            if table(lambda law: isinstance(law, AdaptivePlugInController)).any():
                self.adaptive = AdaptiveTerms(laws, self.resonators, LtiBank)

    def observe(self, measured: np.ndarray) -> None:
        """The measurement y_k (3, S) m, before `step`: the adaptive laws' trackers."""
        if self.adaptive is not None:
            self.adaptive.observe(measured)

    def step(self, error: np.ndarray, ff: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        k = self._tick
        if k < self.fade.shape[2]:
            if k == 0:
                self._e0 = error.copy()
            error = error - self._e0 * self.fade[:, :, k]
            self._tick = k + 1
        res = self.resonators
        e_k = error if res is None else res.add_outputs(error)  # K's input e (1 + R)
        u = self.bank.output(e_k) + ff
        lim = self.limit
        inside = (-lim <= u) & (u <= lim)
        uc = np.where(inside, u, np.where(u > lim, lim, -lim))
        if not self._any_aw or inside.all():
            self.bank.update(e_k)
        else:
            clamped = ~inside
            e_in = np.where(clamped & self.correct, e_k + (uc - u) * self.d_inv, e_k)
            x_new = self.bank.next_state(e_in)
            if self._any_hold:
                frozen = (clamped & self.hold)[self.bank.axis_of_row]
                x_new = np.where(frozen, self.bank.x, x_new)
            self.bank.x = x_new
        if res is not None:
            res.update(error, np.where(self.resonator_w, uc - u, 0.0))
        if self.adaptive is not None:
            self.adaptive.applied(uc)
        return uc, ~inside


def law_bank(laws: list[list[object]]) -> tuple[PidBank | LtiLawBank, np.ndarray | None]:
    """The batched law for per-sample axis laws (one kind per batch) and, for Excited laws,
    the excitation table (3, T)."""
    inner = [[law.law if isinstance(law, Excited) else law for law in row] for row in laws]
    kinds = {type(law) for row in inner for law in row}
    exc = None
    if any(isinstance(law, Excited) for row in laws for law in row):
        tables = {tuple(law._x) for row in laws for law in row
                  if isinstance(law, Excited)}
        if len(tables) != 1 or not all(isinstance(law, Excited) == isinstance(laws[0][j], Excited)
                                       for row in laws for j, law in enumerate(row)):
            raise ValueError("batch: every sample must excite the same axis with one signal")
        table = np.array(next(iter(tables)))
        exc = np.zeros((3, len(table)))
        for j, law in enumerate(laws[0]):
            if isinstance(law, Excited):
                exc[j] = table
    if kinds == {PidController}:
        return PidBank(inner), exc  # type: ignore[arg-type]
    if kinds <= {LtiAxisController, PlugInController, AdaptivePlugInController}:
        return LtiLawBank(inner), exc  # type: ignore[arg-type]
    names = sorted(k.__name__ for k in kinds)
    raise ValueError(f"batch: axis laws {names} are not vectorised (PidController, or "
                     "LtiAxisController and the plug-in internal models; Excited around "
                     "either)")
