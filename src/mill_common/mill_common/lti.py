"""SISO LTI systems in a real block-diagonal (modal) realisation.

The plants and controllers of this machine are stiff (poles from 1e-3 to 6e7 rad/s) and the
published controllers come as zero-pole-gain data. Expanding them into polynomials loses
digits; a modal realisation keeps every pole in its own 1x1 or 2x2 block, so:

- discretisation (exact ZOH, or Tustin) is done block by block and stays block-diagonal;
- DC-matched removal of fast modes (residualisation) is exact and trivial: a removed block's
  static gain moves into the feedthrough;
- a step costs O(order) Python float operations (fast enough for 50k ticks/s in pure Python)
  and is bit-for-bit reproducible in every process that runs it.

Systems with repeated poles have no diagonal form; they are kept as one dense block.
Units are the caller's: the time unit is the second, frequencies are rad/s.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import ArrayLike

from mill_common import numcache

__all__ = ["ModalSystem", "Stepper", "modal_from_zpk", "modal_from_tf", "modal_from_ss",
           "SS", "block_diag_ss", "lft", "feedback_a", "eig_balanced", "freqresp_ss",
           "modal_from_dense", "series"]

# Poles closer than this (relative) are treated as repeated.
_REPEATED_RTOL = 1e-6
# Roots given as conjugate pairs agree with their conjugates to this (relative): the
# rounding of a printed or computed pair, far below any physical difference.
_CONJUGATE_RTOL = 1e-9
# A pole with |Im| <= _REAL_RTOL max(|p|, 1) is real (a 1x1 block).
_REAL_RTOL = 1e-12


@dataclass(frozen=True)
class Block:
    """One diagonal block: x' = a x + b u, y = c x (a: n x n, b: n, c: n)."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray

    @property
    def order(self) -> int:
        return self.a.shape[0]


@dataclass(frozen=True)
class ModalSystem:
    """y = d u + sum of block outputs; `dt` None means continuous time, else the period in s."""

    blocks: tuple[Block, ...]
    d: float
    dt: float | None = None
    _cache: dict = field(default_factory=dict, compare=False, repr=False)

    @property
    def order(self) -> int:
        return sum(b.order for b in self.blocks)

    @property
    def is_discrete(self) -> bool:
        return self.dt is not None

    def poles(self) -> np.ndarray:
        """Poles (continuous: rad/s; discrete: z-plane)."""
        if not self.blocks:
            return np.zeros(0, complex)
        return np.concatenate([np.linalg.eigvals(b.a) for b in self.blocks])

    def to_ss(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Dense (A, B, C, D) with A block-diagonal; B column, C row, D 1x1."""
        n = self.order
        a = np.zeros((n, n))
        b = np.zeros((n, 1))
        c = np.zeros((1, n))
        i = 0
        for blk in self.blocks:
            m = blk.order
            a[i:i + m, i:i + m] = blk.a
            b[i:i + m, 0] = blk.b
            c[0, i:i + m] = blk.c
            i += m
        return a, b, c, np.array([[self.d]])

    def freqresp(self, w: np.ndarray) -> np.ndarray:
        """Complex frequency response at angular frequencies w (rad/s), block by block."""
        w = np.asarray(w, dtype=float)
        s = np.exp(1j * w * self.dt) if self.dt is not None else 1j * w
        h = np.full(s.shape, self.d, dtype=complex)
        for blk in self.blocks:
            m = blk.order
            if m == 1:
                h += blk.c[0] * blk.b[0] / (s - blk.a[0, 0])
            else:
                eye = np.eye(m)
                for i, si in enumerate(s.flat):
                    h.flat[i] += blk.c @ np.linalg.solve(si * eye - blk.a, blk.b)
        return h

    def dcgain(self) -> float:
        """Static gain (s = 0, or z = 1); inf for an integrator."""
        point = 1.0 if self.dt is not None else 0.0
        g = self.d
        for blk in self.blocks:
            m = np.eye(blk.order) * point - blk.a
            if abs(np.linalg.det(m)) < 1e-300:
                return float("inf")
            g += float(blk.c @ np.linalg.solve(m, blk.b))
        return float(g)

    def discretize(self, dt: float, method: str = "tustin") -> ModalSystem:
        """Discretise with period dt (s): 'zoh' (exact, input held) or 'tustin' (bilinear)."""
        if self.dt is not None:
            raise ValueError("system is already discrete")
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"sample period must be positive and finite, got {dt}")
        blocks = []
        d = self.d
        for blk in self.blocks:
            m = blk.order
            if method == "zoh":
                em = np.zeros((m + 1, m + 1))
                em[:m, :m] = blk.a * dt
                em[:m, m] = blk.b * dt
                ex = numcache.expm(em)  # scipy's, cached: a cached run imports no scipy
                blocks.append(Block(ex[:m, :m], ex[:m, m].copy(), blk.c.copy()))
            elif method == "tustin":
                # scipy.signal.cont2discrete's generalised bilinear form, alpha = 1/2.
                ima = np.eye(m) - 0.5 * dt * blk.a
                ad = np.linalg.solve(ima, np.eye(m) + 0.5 * dt * blk.a)
                bd = np.linalg.solve(ima, dt * blk.b)
                cd = np.linalg.solve(ima.T, blk.c)
                d += 0.5 * float(blk.c @ bd)
                blocks.append(Block(ad, bd, cd))
            else:
                raise ValueError(f"unknown discretisation method {method!r} (zoh or tustin)")
        return ModalSystem(tuple(blocks), d, dt)

    def residualize_above(self, cutoff_rad_s: float) -> ModalSystem:
        """Remove the modes faster than cutoff (|pole| > cutoff, rad/s), keeping the DC gain.

        Each removed block's static gain -c a^-1 b moves into the feedthrough (singular
        perturbation of a decoupled block), so the DC gain is unchanged.
        """
        if self.dt is not None:
            raise ValueError("residualise the continuous system, before discretisation")
        kept = []
        d = self.d
        for blk in self.blocks:
            if np.max(np.abs(np.linalg.eigvals(blk.a))) > cutoff_rad_s:
                d -= float(blk.c @ np.linalg.solve(blk.a, blk.b))
            else:
                kept.append(blk)
        return ModalSystem(tuple(kept), d, None)

    def scaled(self, gain: float) -> ModalSystem:
        """The system times a constant (used for unit conversion)."""
        return ModalSystem(
            tuple(replace(b, c=b.c * gain) for b in self.blocks), self.d * gain, self.dt
        )

    def stepper(self) -> Stepper:
        """A fresh state machine (zero state) that steps this discrete system."""
        if self.dt is None:
            raise ValueError("discretise the system before stepping it")
        return Stepper(self)


class Stepper:
    """Per-sample evaluation of a discrete ModalSystem with pure Python floats.

    Convention per sample k: `output(u_k)` gives y_k = C x_k + D u_k; `update(u_k)` moves
    the state to x_{k+1} = A x_k + B u_k. `step(u)` does both.

    The two functions are generated once per system as straight-line Python with the
    coefficients as exact float literals (repr round-trips), which makes a step of an
    order-5 controller cost about a microsecond. The arithmetic order is fixed, so every
    process stepping the same system with the same inputs gets the same bits.
    """

    __slots__ = ("_x", "output", "update", "n")

    def __init__(self, system: ModalSystem) -> None:
        a, b, c, d = system.to_ss()
        n = a.shape[0]
        self.n = n
        self._x = [0.0] * n
        xs = [f"x{i}" for i in range(n)]

        def lin(coefs: Sequence[float], names: Sequence[str]) -> list[str]:
            return [f"{float(k)!r} * {v}" for k, v in zip(coefs, names) if k != 0.0]

        unpack = (f"    {', '.join(xs)}, = X\n" if n else "")
        out_terms = [f"{float(d[0, 0])!r} * u"] + lin(c[0], xs)
        upd = [" + ".join(lin(a[i], xs) + lin([b[i, 0]], ["u"])) or "0.0" for i in range(n)]
        src = (
            "def output(u):\n" + unpack + f"    return {' + '.join(out_terms)}\n"
            "def update(u):\n" + unpack
            + (f"    X[:] = [{', '.join(upd)}]\n" if n else "    pass\n")
        )
        env: dict = {"X": self._x}
        exec(compile(src, f"<stepper order {n}>", "exec"), env)  # generated above, not user input
        self.output = env["output"]
        self.update = env["update"]

    def reset(self) -> None:
        """Zero the state."""
        self._x[:] = [0.0] * self.n

    def step(self, u: float) -> float:
        """Output for input u, then advance the state; returns y_k."""
        y = self.output(u)
        self.update(u)
        return y

    def state(self) -> list[float]:
        """The state vector in block order (for tests and diagnostics)."""
        return list(self._x)


def _check_proper(nz: int, np_: int) -> None:
    if nz > np_:
        raise ValueError(f"improper system: {nz} zeros > {np_} poles")


def modal_from_zpk(zeros: ArrayLike, poles: ArrayLike, gain: float) -> ModalSystem:
    """Continuous modal realisation of k prod(s - z) / prod(s - p).

    Complex zeros and poles must come in conjugate pairs. Residues are computed from the
    factored form (no polynomial expansion), so stiff systems keep their digits.
    """
    z = np.asarray(zeros, dtype=complex).ravel()
    p = np.asarray(poles, dtype=complex).ravel()
    k = float(gain)
    if not (np.all(np.isfinite(z)) and np.all(np.isfinite(p)) and np.isfinite(k)):
        raise ValueError("zeros, poles and gain must be finite")
    _check_proper(len(z), len(p))
    for name, v in (("zeros", z), ("poles", p)):
        if not np.allclose(np.sort_complex(v), np.sort_complex(v.conj()), rtol=_CONJUGATE_RTOL,
                           atol=0):
            raise ValueError(f"complex {name} must come in conjugate pairs")
    d = k if len(z) == len(p) else 0.0
    if len(p) == 0:
        return ModalSystem((), d)
    if _repeated(p):
        return _dense_from_zpk(z, p, k)
    residues = np.array([k * np.prod(pi - z) / np.prod(pi - np.delete(p, i))
                         for i, pi in enumerate(p)])
    return _modal_from_residues(p, residues, d)


def _repeated(p: np.ndarray) -> bool:
    if len(p) < 2:
        return False
    scale = np.maximum(np.abs(p), 1.0)
    gaps = np.abs(p[:, None] - p[None, :]) / np.minimum(scale[:, None], scale[None, :])
    np.fill_diagonal(gaps, np.inf)
    return bool(np.min(gaps) < _REPEATED_RTOL)


def _modal_from_residues(p: np.ndarray, residues: np.ndarray, d: float) -> ModalSystem:
    """Blocks from simple poles p and their residues (conjugate pairs -> real 2x2 blocks).

    Each block is scaled so that its input and output vectors have equal norms.
    """
    blocks = []
    done = np.zeros(len(p), bool)
    for i, pi in enumerate(p):
        if done[i]:
            continue
        r = residues[i]
        if abs(pi.imag) <= _REAL_RTOL * max(abs(pi), 1.0):
            r = float(np.real(r))
            g = np.sqrt(abs(r)) or 1.0
            blocks.append(Block(np.array([[pi.real]]), np.array([g]), np.array([r / g])))
            done[i] = True
        else:
            j = int(np.argmin(np.where(done, np.inf, np.abs(p - pi.conjugate()))))
            done[i] = done[j] = True
            if pi.imag < 0:  # use the upper half-plane member and its residue
                pi, r = pi.conjugate(), residues[j]
            sig, om = pi.real, pi.imag
            g = np.sqrt(2.0 * abs(r)) or 1.0
            blocks.append(Block(
                np.array([[sig, -om], [om, sig]]),
                np.array([g, 0.0]),
                np.array([2.0 * r.real / g, -2.0 * r.imag / g]),
            ))
    blocks.sort(key=lambda b: float(np.max(np.abs(np.linalg.eigvals(b.a)))))
    return ModalSystem(tuple(blocks), float(d))


def _dense_from_zpk(z: np.ndarray, p: np.ndarray, k: float) -> ModalSystem:
    """Repeated poles: one balanced dense block (via scipy's zpk2ss)."""
    import scipy.signal

    a, b, c, d = scipy.signal.zpk2ss(z, p, k)
    return modal_from_ss(np.real(a), np.real(b), np.real(c), float(np.real(d[0, 0])))


def modal_from_tf(num: ArrayLike, den: ArrayLike) -> ModalSystem:
    """Continuous modal realisation of num(s)/den(s) (coefficients in descending powers)."""
    num = np.trim_zeros(np.asarray(num, dtype=float), "f")
    den = np.trim_zeros(np.asarray(den, dtype=float), "f")
    if len(den) == 0 or not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        raise ValueError("numerator and denominator must be finite, denominator non-zero")
    if len(num) == 0:
        return ModalSystem((), 0.0)
    _check_proper(len(num) - 1, len(den) - 1)
    zeros = np.roots(num)
    poles = np.roots(den)
    return modal_from_zpk(zeros, poles, num[0] / den[0])


def modal_from_ss(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: float) -> ModalSystem:
    """Continuous modal realisation of a SISO state-space system.

    Distinct eigenvalues: diagonalised by its (balanced) eigenvectors, residues c_i b_i.
    Repeated eigenvalues: kept as one balanced dense block.
    """
    a = np.atleast_2d(np.asarray(a, dtype=float))
    b = np.asarray(b, dtype=float).reshape(-1)
    c = np.asarray(c, dtype=float).reshape(-1)
    d = float(np.asarray(d, dtype=float).reshape(-1)[0])
    if not all(np.all(np.isfinite(m)) for m in (a, b, c)) or not np.isfinite(d):
        raise ValueError("state-space matrices must be finite")
    if a.size == 0:
        return ModalSystem((), d)
    import scipy.linalg

    _, (sca, _) = scipy.linalg.matrix_balance(a, permute=False, separate=True)
    a = a * (1.0 / sca)[:, None] * sca[None, :]
    b = b / sca
    c = c * sca
    p, v = np.linalg.eig(a)
    if _repeated(p) or np.linalg.cond(v) > 1e6:
        return ModalSystem((Block(a, b, c),), d)
    bm = np.linalg.solve(v, b.astype(complex))
    cm = c @ v
    return _modal_from_residues(p, cm * bm, d)


# --------------------------------------------------------------------------------------
# dense state-space helpers (interconnections for the stability gate and synthesis)
# --------------------------------------------------------------------------------------
SS = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def block_diag_ss(systems: Sequence[SS]) -> SS:
    """Dense (A, B, C, D) of systems side by side (inputs and outputs stacked)."""
    import scipy.linalg

    a, b, c, d = (scipy.linalg.block_diag(*[s[i] for s in systems]) for i in range(4))
    return a, b, c, d


def lft(p: SS, k: SS, n_u: int = 1, n_y: int = 1) -> SS:
    """Lower LFT: the closed loop w -> z of the plant p with u = K y.

    p's last `n_u` inputs are u and its last `n_y` outputs are y; the rest are w and z.
    """
    a, b, c, d = p
    ak, bk, ck, dk = (np.atleast_2d(x) for x in k)
    b1, b2 = b[:, :b.shape[1] - n_u], b[:, b.shape[1] - n_u:]
    c1, c2 = c[:c.shape[0] - n_y], c[c.shape[0] - n_y:]
    ny_z, nu_w = c.shape[0] - n_y, b.shape[1] - n_u
    d11, d12 = d[:ny_z, :nu_w], d[:ny_z, nu_w:]
    d21, d22 = d[ny_z:, :nu_w], d[ny_z:, nu_w:]
    m = np.linalg.inv(np.eye(n_u) - dk @ d22)  # u = m (ck xk + dk c2 x + dk d21 w)
    fx, fk, fw = m @ dk @ c2, m @ ck, m @ dk @ d21
    yx, yk, yw = c2 + d22 @ fx, d22 @ fk, d21 + d22 @ fw
    acl = np.block([[a + b2 @ fx, b2 @ fk], [bk @ yx, ak + bk @ yk]])
    bcl = np.vstack([b1 + b2 @ fw, bk @ yw])
    ccl = np.hstack([c1 + d12 @ fx, d12 @ fk])
    return acl, bcl, ccl, d11 + d12 @ fw


def feedback_a(plant: SS, ctrl: SS) -> np.ndarray:
    """State matrix of the loop e = -y, u = K e (r = 0), for square MIMO plant and controller."""
    ap, bp, cp, dp = plant
    ny, nu = cp.shape[0], bp.shape[1]
    # generalised plant with no exogenous channels: inputs u, outputs e = -y
    gp = (ap, bp, -cp, -dp)
    return lft(gp, ctrl, n_u=nu, n_y=ny)[0]


def eig_balanced(a: np.ndarray) -> np.ndarray:
    """Eigenvalues after balancing (the stiff interconnections need it)."""
    if a.size == 0:
        return np.zeros(0, complex)
    import scipy.linalg

    ab, _ = scipy.linalg.matrix_balance(a, permute=True)
    return np.linalg.eigvals(ab)


def freqresp_ss(sys_: SS, w: np.ndarray, dt: float | None) -> np.ndarray:
    """MIMO frequency response (len(w), ny, nu) of a dense system at w (rad/s);
    dt None: continuous (s = jw), else discrete with period dt (z = e^{jw dt})."""
    a, b, c, d = sys_
    w = np.asarray(w, float)
    s = 1j * w if dt is None else np.exp(1j * w * dt)
    if a.shape[0] == 0:
        return np.broadcast_to(d, (len(w),) + d.shape).astype(complex)
    m = s[:, None, None] * np.eye(a.shape[0])[None] - a[None]
    x = np.linalg.solve(m, np.broadcast_to(b, (len(w),) + b.shape))
    return c[None] @ x + d[None]


def modal_from_dense(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: float,
                     dt: float | None) -> ModalSystem:
    """A SISO dense system (continuous or discrete with period dt) in modal form."""
    m = modal_from_ss(a, b, c, d)
    return ModalSystem(m.blocks, m.d, dt)


def series(first: ModalSystem, second: ModalSystem) -> ModalSystem:
    """second(first(u)): the cascade of two SISO systems of the same kind, in modal form."""
    if first.dt != second.dt:
        raise ValueError("series: both systems must have the same sample period")
    a1, b1, c1, d1 = first.to_ss()
    a2, b2, c2, d2 = second.to_ss()
    n1, n2 = a1.shape[0], a2.shape[0]
    a = np.block([[a1, np.zeros((n1, n2))], [b2 @ c1, a2]])
    b = np.vstack([b1, b2 @ d1])
    c = np.hstack([d2 @ c1, c2])
    return modal_from_dense(a, b, c, float((d2 @ d1)[0, 0]), first.dt)
