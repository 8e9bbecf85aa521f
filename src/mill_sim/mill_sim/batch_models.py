"""Batched model-based laws for `mill_sim.batch` (pure numpy, (3, S) arrays: axes x
samples, as in `batch_banks`).

- `FeedforwardBank`: `mill_control.feedforward.ModelInverseFeedforward` of each axis;
- `RotatingTerms`: the resonators (and integrators) of the plug-in internal model
  (`mill_control.internal_model.PlugInController`) and of the reference-shift
  cross-coupling (`ReferenceCrossCoupling`);
- `ReferenceCcBank`: that cross-coupling (contour error m in, reference shift m out);
- `AdaptiveTerms`: the adaptive plug-in's frequency trackers, retuning the resonators.

Each repeats the scalar law's arithmetic in its order, so a sample's numbers are the
per-tick object's (tested against the offline loop to 1e-12 relative). Terms an axis or a
sample lacks are zero padding, which adds exactly nothing (at most the sign of a zero).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from mill_common.lti import ModalSystem
from mill_control.feedforward import ModelInverseFeedforward
from mill_control.internal_model import ReferenceCrossCoupling

__all__ = ["AdaptiveTerms", "FeedforwardBank", "RotatingTerms", "ReferenceCcBank"]

# (cos theta, sin theta, g real, g imag, g_w real, g_w imag) of one term
Term = tuple[float, float, float, float, float, float]


class RotatingTerms:
    """Up to R rotating states per axis and sample, (R, 3, S) each:
    x0' = c x0 - s x1 + gr e + wr w, x1' = s x0 + c x1 + gi e + wi w (e m, w V).

    An integrator (harmonic 0: x0' = x0 + gr e + wr w) is the term with c = 1, s = 0."""

    def __init__(self, terms: Sequence[Sequence[Sequence[Term]]]) -> None:
        """`terms[sample][axis]`: that axis' terms in the scalar law's order."""
        s_count = len(terms)
        self.count = max((len(t) for row in terms for t in row), default=0)
        coef = np.zeros((6, self.count, 3, s_count))
        for s, row in enumerate(terms):
            for j, axis_terms in enumerate(row):
                for r, term in enumerate(axis_terms):
                    coef[:, r, j, s] = term
        self.c, self.s, self.gr, self.gi, self.wr, self.wi = coef
        self.x0 = np.zeros((self.count, 3, s_count))
        self.x1 = np.zeros((self.count, 3, s_count))

    def add_outputs(self, start: np.ndarray) -> np.ndarray:
        """start + x0 of each term, in term order (3, S)."""
        acc = start
        for r in range(self.count):
            acc = acc + self.x0[r]
        return acc

    def update(self, e: np.ndarray, w: np.ndarray | None = None) -> None:
        """Advance every term with its input e (3, S) and, if given, the clamp's w (3, S)."""
        x0, x1 = self.x0, self.x1
        n0 = self.c * x0 - self.s * x1 + self.gr * e
        n1 = self.s * x0 + self.c * x1 + self.gi * e
        if w is not None:
            n0 = n0 + self.wr * w
            n1 = n1 + self.wi * w
        self.x0, self.x1 = n0, n1


def plug_in_terms(raw: Sequence[tuple[int, float, float, float, float, float, float]]
                  ) -> list[Term]:
    """A PlugInController's `_terms` (h, c, s, gr, gi, wr, wi) as RotatingTerms rows."""
    return [(c, s, gr, gi, wr, wi) if h else (1.0, 0.0, gr, 0.0, wr, 0.0)
            for h, c, s, gr, gi, wr, wi in raw]


class ReferenceCcBank:
    """`ReferenceCrossCoupling` of S samples: step(contour (3, S) m) -> shift (3, S) m."""

    def __init__(self, laws: Sequence[ReferenceCrossCoupling]) -> None:
        rows: list[list[list[Term]]] = []
        for law in laws:
            per_axis: list[list[Term]] = [[], [], []]
            for i, c, s, gr, gi in law._terms:
                per_axis[i].append((c, s, gr, gi, 0.0, 0.0))
            rows.append(per_axis)
        self.terms = RotatingTerms(rows)
        self._zero = np.zeros((3, len(laws)))

    def step(self, contour: np.ndarray) -> np.ndarray:
        out = self.terms.add_outputs(self._zero)
        self.terms.update(contour)
        return out


class FeedforwardBank:
    """The model-inverse feedforward (V) of the three axes of S samples (None: none).

    The setpoint is every sample's, so each distinct design is stepped once (D columns)
    and spread to its samples."""

    def __init__(self, ffs: Sequence[Sequence[ModelInverseFeedforward | None]]) -> None:
        columns: dict[tuple[int, ...], int] = {}
        designs: list[Sequence[ModelInverseFeedforward | None]] = []
        col = []
        for row in ffs:
            key = tuple(id(f) for f in row)
            if key not in columns:
                columns[key] = len(designs)
                designs.append(row)
            col.append(columns[key])
        given = [f for row in designs for f in row if f is not None]
        if not given:
            raise ValueError("batch: no feedforward to step")
        if len({f.half_t for f in given}) != 1:
            raise ValueError("batch: feedforwards at different rates")
        self.half_t = given[0].half_t
        d_count = len(designs)
        poles = max(len(f._poles) for f in given)
        self.q = np.zeros((3, 3, d_count))  # q0, q1, q2 of (axis, design)
        self.mode = np.zeros((5, poles, 3, d_count))  # residue, phi, g0, g1, g2
        for d, row in enumerate(designs):
            for j, f in enumerate(row):
                if f is None:
                    continue
                self.q[:, j, d] = f.q
                for i in range(len(f._poles)):
                    self.mode[:, i, j, d] = (f._residues[i], f._phi[i], *f._gamma[i])
        self.poles = poles
        self.w = np.zeros((poles, 3, d_count))
        self.a_prev = np.zeros(3)
        self.col = None if d_count == 1 else np.array(col)
        self._designs = designs[0] if d_count == 1 else None

    def table(self, position: np.ndarray, velocity: np.ndarray, acceleration: np.ndarray
              ) -> np.ndarray | None:
        """With one design: u_ff of every tick, (T, 3, 1), from the setpoint's (T, 3)
        tables, by the design's own `ModelInverseFeedforward` objects (stepped here: each
        is the bank's); None with several (step them tick by tick)."""
        if self._designs is None:
            return None
        out = np.zeros((len(position), 3, 1))
        for j, f in enumerate(self._designs):
            if f is None:
                continue
            col = out[:, j, 0]
            for k, (p, v, a) in enumerate(zip(position[:, j].tolist(), velocity[:, j].tolist(),
                                              acceleration[:, j].tolist())):
                col[k] = f.step(p, v, a)
        return out

    def step(self, position: np.ndarray, velocity: np.ndarray, acceleration: np.ndarray
             ) -> np.ndarray:
        """u_ff (3, S) (or (3, 1): one design) for the setpoint of this tick, (3,) each."""
        h = self.half_t
        a = acceleration + 0.5 * (acceleration - self.a_prev)
        self.a_prev = acceleration
        p = (position + velocity * h + 0.5 * acceleration * h * h)[:, None]
        v = (velocity + acceleration * h)[:, None]
        a = a[:, None]
        acc = acceleration[:, None]
        q0, q1, q2 = self.q
        u = q0 * p + q1 * v + q2 * a
        res, phi, g0, g1, g2 = self.mode
        w = self.w
        for i in range(self.poles):
            u = u + res[i] * w[i]
            w[i] = phi[i] * w[i] + g0[i] * p + g1[i] * v + g2[i] * acc
        return u if self.col is None else u[:, self.col]


class AdaptiveTerms:
    """`AdaptivePlugInController`'s frequency trackers (`mill_control.frequency_tracker`)
    and the retuning of its resonators, for the (axis, sample) entries that have one.

    `observe(y)` (the measurement y_k, (3, S) m) updates each tracker and interpolates the
    resonator terms from the law's grid of designs into `terms` (a `RotatingTerms`);
    `applied(u)` (the clamped command, V) advances the trackers' nominal models. The arccos
    is libm's (Python's math.acos: numpy's is vectorised and differs in the last bits)."""

    def __init__(self, laws: Sequence[Sequence[object]], terms: RotatingTerms,
                 bank: Callable[[list[list[ModalSystem]]], Any]) -> None:
        """`bank`: batches the trackers' nominal models ([sample][axis] -> an object with
        `output(u)` and `update(u)` on (3, S), as `batch_banks.LtiBank`)."""
        from mill_control.internal_model import AdaptivePlugInController

        s_count = len(laws)
        self.terms = terms
        self.mask = np.array([[isinstance(law, AdaptivePlugInController) for law in row]
                              for row in laws]).T
        entries = [(j, s, law) for s, row in enumerate(laws) for j, law in enumerate(row)
                   if isinstance(law, AdaptivePlugInController)]
        first = entries[0][2]
        self.grid_n = len(first._grid)
        if any(len(law._grid) != self.grid_n or law.tracker.dt != first.tracker.dt
               for _, _, law in entries):
            raise ValueError("batch: adaptive internal models on different grids or rates")
        self.dt = first.tracker.dt
        shape = (3, s_count)
        zeros = np.zeros(shape)
        self.g0, self.dg, self.rho, self.mu, self.lam, self.lo, self.hi, self.a = (
            zeros.copy() for _ in range(8))
        self.x1, self.x2, self.p = zeros.copy(), zeros.copy(), zeros.copy()
        # grid x 6 coefficients x terms, flattened over (axis, sample): (G, 6 R, 3 S)
        table = np.zeros((self.grid_n, 6, terms.count, 3, s_count))
        models = [[first.tracker.model] * 3 for _ in range(s_count)]
        for j, s, law in entries:
            tr = law.tracker
            self.g0[j, s], self.dg[j, s] = law._grid[0], law._grid[1] - law._grid[0]
            self.rho[j, s], self.mu[j, s], self.lam[j, s] = tr.rho, tr.mu, tr.lam
            self.lo[j, s], self.hi[j, s], self.a[j, s] = tr._lo, tr._hi, tr._a
            models[s][j] = tr.model
            for g, row in enumerate(law._table):
                for r, term in enumerate(plug_in_terms(row)):
                    table[g, :, r, j, s] = term
        self.table = table.reshape(self.grid_n, 6 * terms.count, 3 * s_count)
        self.model = bank(models)
        self._flat = np.flatnonzero(self.mask.reshape(-1))
        self._cols = np.arange(3 * s_count)
        self._zero = zeros

    def observe(self, y: np.ndarray) -> None:
        """`FrequencyTracker.update` then `AdaptivePlugInController.observe`'s retuning."""
        d = y - self.model.output(self._zero)
        a, rho = self.a, self.rho
        x = d + rho * a * self.x1 - rho * rho * self.x2
        eps = x - a * self.x1 + self.x2
        self.p = self.lam * self.p + (1.0 - self.lam) * self.x1 * self.x1
        with np.errstate(all="ignore"):
            moved = a + self.mu * eps * self.x1 / self.p
        moved = np.where(moved < self.lo, self.lo, np.where(moved > self.hi, self.hi, moved))
        self.a = np.where(self.mask & (self.p > 0.0), moved, a)
        self.x2, self.x1 = self.x1, x
        half = (0.5 * self.a).reshape(-1)
        w = np.zeros(half.shape)
        w[self._flat] = [math.acos(v) for v in half[self._flat].tolist()]
        w = w.reshape(self.a.shape) / self.dt
        with np.errstate(all="ignore"):
            f = (w - self.g0) / self.dg
        f = np.where(self.mask, f, 0.0)
        i = np.minimum(np.maximum(np.trunc(f), 0.0), self.grid_n - 2.0)
        t = np.minimum(np.maximum(f - i, 0.0), 1.0)
        row = i.reshape(-1).astype(np.intp)
        lo = self.table[row, :, self._cols].T  # (6 R, 3 S)
        hi = self.table[row + 1, :, self._cols].T
        tuned = (lo + t.reshape(-1) * (hi - lo)).reshape(6, self.terms.count, *self.a.shape)
        for k, name in enumerate(("c", "s", "gr", "gi", "wr", "wi")):
            setattr(self.terms, name, np.where(self.mask, tuned[k], getattr(self.terms, name)))

    def applied(self, u: np.ndarray) -> None:
        self.model.update(u)
