"""The distance of many points to a path of many parts, in memory that follows the points and
the parts (not their product) and in time that follows how many parts are near each point.

`PartSet` keeps a box per part and a tree of boxes over runs of consecutive parts (a
program's moves lie one after the other, so a run's box is small). A query goes through the
points in chunks; per chunk it descends the tree, nearest box first, and measures a part
only for the points whose distance to its box is below the best distance found so far
(measuring every part for every point would hold a parts x points array: 200k moves
against a run's 20k-tick chunk is 32 GB).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .paths import Arc, Curve, Hold, Line, line_distance

__all__ = ["PartSet", "part_box"]

_LEAF = 16  # consecutive parts per leaf of the box tree
_FANOUT = 8  # children per node above the leaves
_CHUNK = 1024  # points per query chunk (consecutive points of a run lie close together)


def part_box(part: Curve) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper corner [m] of a box holding `part` (infinite if its kind has no
    box: it is then measured for every point)."""
    if isinstance(part, Line):
        return np.minimum(part.start, part.end), np.maximum(part.start, part.end)
    if isinstance(part, Arc):  # the box of its whole circle
        half = part.radius * np.sqrt(np.clip(1.0 - part.normal**2, 0.0, 1.0))
        return part.center - half, part.center + half
    if isinstance(part, Hold):
        return part.position.copy(), part.position.copy()
    box = getattr(part, "box", None)
    if box is not None:
        lo, hi = box()
        return np.asarray(lo, float), np.asarray(hi, float)
    return np.full(3, -np.inf), np.full(3, np.inf)


def _box_distance(q: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Distance [m] of points q (m, 3) to boxes (k, 3): (k, m)."""
    gap = np.maximum(np.maximum(lo[:, None, :] - q[None], q[None] - hi[:, None, :]), 0.0)
    return np.sqrt(np.einsum("kmi,kmi->km", gap, gap))


class PartSet:
    """Parts of a path and the tree of their boxes (see the module docstring): leaves of
    `_LEAF` consecutive parts (their lines measured together, other parts one by one), and
    above them runs of `_FANOUT` boxes."""

    def __init__(self, parts: Sequence[Curve]) -> None:
        if not parts:
            raise ValueError("nearest: no parts")
        self.parts = list(parts)
        n = len(self.parts)
        boxes = [part_box(p) for p in self.parts]
        lo = np.array([b[0] for b in boxes]).reshape(n, 3)
        hi = np.array([b[1] for b in boxes]).reshape(n, 3)
        self.is_line = np.array([isinstance(p, Line) for p in self.parts])
        self.a = np.zeros((n, 3))  # lines: start, unit direction, length
        self.u = np.zeros((n, 3))
        self.length = np.zeros(n)
        for i in np.flatnonzero(self.is_line):
            line = self.parts[i]
            assert isinstance(line, Line)
            self.a[i], self.u[i], self.length[i] = line.start, line.direction, line.length
        self.levels = [_group(lo, hi, _LEAF)]  # level 0: the leaves; above: runs of boxes
        while len(self.levels[-1][0]) > _FANOUT:
            self.levels.append(_group(*self.levels[-1], _FANOUT))

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Exact distance [m] of each (N, 3) point to the nearest part."""
        q = np.asarray(points, dtype=float).reshape(-1, 3)
        out = np.empty(len(q))
        for i in range(0, len(q), _CHUNK):
            out[i:i + _CHUNK] = self._chunk(q[i:i + _CHUNK])
        return out

    def _chunk(self, q: np.ndarray) -> np.ndarray:
        best = self._seed(q)
        top = len(self.levels) - 1
        self._visit(q, best, top, np.arange(len(self.levels[top][0])), np.arange(len(q)))
        return best

    def _visit(self, q: np.ndarray, best: np.ndarray, level: int, nodes: np.ndarray,
               idx: np.ndarray) -> None:
        """Measure the points `idx` against the nodes of `level`, nearest box first."""
        lo, hi = self.levels[level]
        lb = _box_distance(q[idx], lo[nodes], hi[nodes])  # (nodes, points)
        for j in np.argsort(lb.min(axis=1), kind="stable"):
            keep = idx[lb[j] < best[idx]]
            if not keep.size:
                continue
            node = int(nodes[j])
            if level == 0:
                best[keep] = np.minimum(best[keep], self._leaf(node, q[keep]))
            else:
                below = len(self.levels[level - 1][0])
                children = np.arange(node * _FANOUT, min((node + 1) * _FANOUT, below))
                self._visit(q, best, level - 1, children, keep)

    def _seed(self, q: np.ndarray) -> np.ndarray:
        """An upper bound of each point's distance: to the parts of the leaf that a greedy
        descent (the nearest child box at every level) reaches, all points at once."""
        m = len(q)
        top = len(self.levels) - 1
        cur = _box_distance(q, *self.levels[top]).argmin(axis=0)
        for level in range(top, 0, -1):
            lo, hi = self.levels[level - 1]
            children = cur[:, None] * _FANOUT + np.arange(_FANOUT)
            valid = children < len(lo)
            c = np.where(valid, children, 0)
            gap = np.maximum(np.maximum(lo[c] - q[:, None], q[:, None] - hi[c]), 0.0)
            lb = np.where(valid, np.einsum("mfi,mfi->mf", gap, gap), np.inf)
            cur = c[np.arange(m), lb.argmin(axis=1)]
        best = np.full(m, np.inf)
        parts = cur[:, None] * _LEAF + np.arange(_LEAF)
        valid = parts < len(self.parts)
        parts = np.where(valid, parts, 0)
        lines = valid & self.is_line[parts]
        if lines.any():
            d = line_distance(q[:, None, :], self.a[parts], self.u[parts], self.length[parts])
            best = np.where(lines, d, np.inf).min(axis=1)
        for leaf in np.unique(cur[(valid & ~lines).any(axis=1)]):
            at = np.flatnonzero(cur == leaf)
            best[at] = np.minimum(best[at], self._leaf(int(leaf), q[at]))
        return best

    def _leaf(self, leaf: int, q: np.ndarray) -> np.ndarray:
        """Distance of the points q to the nearest part of `leaf`."""
        i0, i1 = leaf * _LEAF, min((leaf + 1) * _LEAF, len(self.parts))
        d = np.full(len(q), np.inf)
        lines = np.flatnonzero(self.is_line[i0:i1]) + i0
        if lines.size:
            d = line_distance(q[None, :, :], self.a[lines][:, None], self.u[lines][:, None],
                               self.length[lines][:, None]).min(axis=0)
        for i in np.flatnonzero(~self.is_line[i0:i1]) + i0:
            d = np.minimum(d, self.parts[i].distance(q))
        return d


def _group(lo: np.ndarray, hi: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    """The boxes of consecutive runs of `size` boxes."""
    n = math.ceil(len(lo) / size)
    pad = n * size - len(lo)
    lo_p = np.concatenate([lo, np.full((pad, 3), np.inf)]).reshape(n, size, 3)
    hi_p = np.concatenate([hi, np.full((pad, 3), -np.inf)]).reshape(n, size, 3)
    return lo_p.min(axis=1), hi_p.max(axis=1)
