"""The batch simulator's vectorised parts (`mill_bringup.batch`): N samples of 3-axis
linear systems and control laws stepped as (3, N) numpy arrays, in the arithmetic order of
`mill_common.lti.Stepper` and the `mill_control` laws, so that each sample equals the
scalar loop bit for bit. Volts and metres as the laws they batch.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mill_common.lti import ModalSystem
from mill_control.excited import Excited
from mill_control.hinf import LtiAxisController
from mill_control.pid import PidController

__all__ = ["LtiBank", "PidBank", "LtiLawBank", "law_bank", "clip"]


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
    """`mill_control.hinf.LtiAxisController` for the three axes of S samples."""

    def __init__(self, laws: Sequence[Sequence[LtiAxisController]]) -> None:
        self.bank = LtiBank([[law.discrete for law in row] for row in laws])
        self.limit = np.array([[law.limit_v for law in row] for row in laws]).T
        aw = np.array([[law.anti_windup for law in row] for row in laws]).T
        # the conditioning gain 1/D of each law; None there = hold the state while clamped
        dinv = [[law._d_inv for law in row] for row in laws]
        self.d_inv = np.array([[v if v is not None else 0.0 for v in r] for r in dinv]).T
        self.correct = aw & np.array([[v is not None for v in r] for r in dinv]).T
        self.hold = aw & ~self.correct
        self._any_aw = bool(aw.any())

    def step(self, error: np.ndarray, ff: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        u = self.bank.output(error) + ff
        lim = self.limit
        inside = (-lim <= u) & (u <= lim)
        uc = np.where(inside, u, np.where(u > lim, lim, -lim))
        if not self._any_aw or inside.all():
            self.bank.update(error)
        else:
            clamped = ~inside
            e_in = np.where(clamped & self.correct, error + (uc - u) * self.d_inv, error)
            x_new = self.bank.next_state(e_in)
            frozen = (clamped & self.hold)[self.bank.axis_of_row]
            self.bank.x = np.where(frozen, self.bank.x, x_new)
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
    if kinds == {LtiAxisController}:
        return LtiLawBank(inner), exc  # type: ignore[arg-type]
    raise ValueError(f"batch: axis laws {sorted(k.__name__ for k in kinds)} are not vectorised "
                     "(one of PidController, LtiAxisController, Excited per batch)")
