"""Mixed-sensitivity H-infinity synthesis (the core that `millctl synth` wraps).

Problem (per axis, SISO): minimise || [Ws S; W2 K S; Wt T] ||_inf with S = 1/(1 + G K),
T = G K S, the plant G in micrometres per volt (the weights of the source are defined for
an error in um) and the controller K in volts per micrometre, u = K e.

Numerics (see the project's thesis-facts note):
- the generalised plant is assembled from modal realisations of G and the weights (a
  companion-form realisation, as `control.augw` builds, makes the near-optimal controller
  jump erratically with gamma for the Z axis);
- slycot `sb10ad` first estimates gamma_opt (its default bisection + scan), then is called
  again with job=4 ("suboptimal controller only") at the fixed gamma = gamma_factor *
  gamma_opt: the gamma-optimal controller itself can be numerically broken;
- the achieved closed-loop norm is checked on a dense frequency grid (and the closed loop
  for stability), and the result is refused if it exceeds gamma by more than 1 %;
- the slycot call runs in a child process with a time limit.

The published Kx and Kz are reproduced at gamma ~ 1.0015 gamma_opt (see the tests).
"""

from __future__ import annotations

import math
import multiprocessing
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.linalg

from mill_common.lti import ModalSystem, freqresp_ss, lft, modal_from_ss, modal_from_tf
from mill_common.resources import write_text_atomic

__all__ = [
    "SynthesisError",
    "SynthesisResult",
    "Weights",
    "closed_loop_norm",
    "generalized_plant",
    "synthesize",
    "write_controller_file",
]

# verification grid (rad/s) and tolerance on the achieved norm
GRID_W = np.logspace(-4, 9, 2000)
NORM_RTOL = 0.01
# A root with |Im| <= _REAL_RTOL max(|x|, 1) is written as real (controller files).
_REAL_RTOL = 1e-12


class SynthesisError(RuntimeError):
    """The synthesis failed or its result did not pass verification."""


Poly = tuple[tuple[float, ...], tuple[float, ...]]


def _poly(num: Sequence[float], den: Sequence[float]) -> Poly:
    n = np.trim_zeros(np.asarray(num, float).ravel(), "f")
    d = np.trim_zeros(np.asarray(den, float).ravel(), "f")
    if len(d) == 0 or not (np.all(np.isfinite(n)) and np.all(np.isfinite(d))):
        raise ValueError("weight: numerator and denominator must be finite, denominator non-zero")
    if len(n) > len(d):
        raise ValueError("weight must be proper")
    return tuple(float(x) for x in n) or (0.0,), tuple(float(x) for x in d)


@dataclass(frozen=True)
class Weights:
    """The three weights as transfer functions (num, den) in s (rad/s), for an error in um.

    ws weights the sensitivity S, w2 the control K S (V per um), wt the complementary
    sensitivity T.
    """

    ws: Poly
    w2: Poly
    wt: Poly

    @classmethod
    def from_params(cls, a: float, m: float, w0: float, max_control: float,
                    w0_t: float | None = None) -> Weights:
        """The source's weight form (w0, w0_t in rad/s; w0_t defaults to w0).

        Ws = (s/M + w0)/(s + w0 A), W2 = 1/max_control, Wt = (w0_t/M + s)/(A s + w0_t).
        """
        for name, v in (("A", a), ("M", m), ("w0", w0), ("max_control", max_control)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"weight parameter {name} must be positive, got {v}")
        wt0 = w0 if w0_t is None else w0_t
        if not (math.isfinite(wt0) and wt0 > 0):
            raise ValueError(f"weight parameter w0_t must be positive, got {w0_t}")
        return cls(
            ws=_poly([1.0 / m, w0], [1.0, w0 * a]),
            w2=_poly([1.0 / max_control], [1.0]),
            wt=_poly([1.0, wt0 / m], [a, wt0]),
        )

    @classmethod
    def from_tf(cls, ws: tuple[Sequence[float], Sequence[float]],
                w2: tuple[Sequence[float], Sequence[float]] | float,
                wt: tuple[Sequence[float], Sequence[float]]) -> Weights:
        """Explicit weights as (num, den) pairs; w2 may be a plain number."""
        w2p = ([float(w2)], [1.0]) if isinstance(w2, (int, float)) else w2
        return cls(ws=_poly(*ws), w2=_poly(*w2p), wt=_poly(*wt))

    @classmethod
    def from_zpk(cls, ws: tuple[Sequence[complex], Sequence[complex], float],
                 w2: tuple[Sequence[complex], Sequence[complex], float] | float,
                 wt: tuple[Sequence[complex], Sequence[complex], float]) -> Weights:
        """Explicit weights as (zeros, poles, gain) triples; w2 may be a plain number."""
        def tf(z, p, k):
            return np.real(k * np.poly(z)), np.real(np.poly(p))
        w2p = ([float(w2)], [1.0]) if isinstance(w2, (int, float)) else tf(*w2)
        return cls(ws=_poly(*tf(*ws)), w2=_poly(*w2p), wt=_poly(*tf(*wt)))


def _ss(p: Poly) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    num, den = p
    if len(den) == 1:
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[num[0] / den[0]]])
    return modal_from_tf(num, den).to_ss()


def generalized_plant(plant_num: Sequence[float], plant_den: Sequence[float],
                      weights: Weights) -> tuple[np.ndarray, ...]:
    """(A, B, C, D) of the generalised plant, inputs [w, u], outputs [Ws e, W2 u, Wt y, e].

    e = w - G u (G in um/V); the realisation is modal (block-diagonal) per subsystem.
    """
    ag, bg, cg, dg = _ss(_poly(plant_num, plant_den))
    a_s, bs, cs, ds = _ss(weights.ws)
    a2, b2, c2, d2 = _ss(weights.w2)
    at, bt, ct, dt = _ss(weights.wt)
    ng, ns, nt, n2 = len(ag), len(a_s), len(at), len(a2)
    n = ng + ns + nt + n2
    g, s_, t_, w_ = (slice(0, ng), slice(ng, ng + ns), slice(ng + ns, ng + ns + nt),
                     slice(ng + ns + nt, n))
    a = np.zeros((n, n))
    b = np.zeros((n, 2))
    c = np.zeros((4, n))
    d = np.zeros((4, 2))
    a[g, g] = ag
    b[g, 1:] = bg
    a[s_, s_] = a_s
    a[s_, g] = -bs @ cg
    b[s_, :1] = bs
    b[s_, 1:] = -bs @ dg
    a[t_, t_] = at
    a[t_, g] = bt @ cg
    b[t_, 1:] = bt @ dg
    a[w_, w_] = a2
    b[w_, 1:] = b2
    c[0, s_] = cs
    c[0, g] = -(ds @ cg)
    d[0] = [ds[0, 0], -(ds @ dg)[0, 0]]
    c[1, w_] = c2
    d[1, 1] = d2[0, 0]
    c[2, t_] = ct
    c[2, g] = (dt @ cg)
    d[2, 1] = (dt @ dg)[0, 0]
    c[3, g] = -cg
    d[3] = [1.0, -dg[0, 0]]
    return a, b, c, d


def closed_loop_norm(p: tuple[np.ndarray, ...], k: tuple[np.ndarray, ...],
                     w: np.ndarray = GRID_W) -> tuple[float, float, float]:
    """(peak gain on the grid refined at its maximum, frequency rad/s, max closed-loop Re pole).

    The closed loop has one input, so its gain is the 2-norm of the output vector.
    """
    cl = lft(p, tuple(np.atleast_2d(x) for x in k))  # type: ignore[arg-type]
    acl = cl[0]

    def gain(ws: np.ndarray) -> np.ndarray:
        return np.linalg.norm(freqresp_ss(cl, ws, None)[:, :, 0], axis=1)

    g = gain(w)
    i = int(np.argmax(g))
    lo, hi = w[max(i - 1, 0)], w[min(i + 1, len(w) - 1)]
    fine = np.geomspace(lo, hi, 201)
    gf = gain(fine)
    j = int(np.argmax(gf))
    peak, wpk = (float(gf[j]), float(fine[j])) if gf[j] > g[i] else (float(g[i]), float(w[i]))
    re_max = float(np.max(np.linalg.eigvals(acl).real))
    return peak, wpk, re_max


def _sb10ad_worker(conn, p: tuple[np.ndarray, ...], gamma_factor: float,
                   gamma: float | None) -> None:
    """Child process: gamma_opt estimate, then the suboptimal controller at fixed gamma."""
    import signal

    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # not the parent's handler: just end
    try:
        import slycot

        a, b, c, d = p
        n, m, np_ = a.shape[0], b.shape[1], c.shape[0]
        gopt = float(slycot.sb10ad(n, m, np_, 1, 1, 1e100, a, b, c, d)[0])
        g = gamma if gamma is not None else gamma_factor * gopt
        out = slycot.sb10ad(n, m, np_, 1, 1, g, a, b, c, d, job=4)
        conn.send(("ok", gopt, float(g), tuple(np.asarray(x) for x in out[1:5]),
                   np.asarray(out[9])))
    except Exception as exc:  # any failure is reported to the parent
        conn.send(("error", type(exc).__name__, str(exc).strip().replace("\n", " ")))
    finally:
        conn.close()


def _run_limited(p: tuple[np.ndarray, ...], gamma_factor: float, gamma: float | None,
                 time_limit_s: float) -> tuple:
    methods = multiprocessing.get_all_start_methods()
    ctx = (multiprocessing.get_context("fork") if "fork" in methods
           else multiprocessing.get_context("spawn"))
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_sb10ad_worker, args=(child, p, gamma_factor, gamma),
                       daemon=True)
    proc.start()
    child.close()
    try:
        if not parent.poll(time_limit_s):
            raise TimeoutError(
                f"H-infinity synthesis did not finish within {time_limit_s:g} s; "
                "raise time_limit_s or simplify the weights")
        msg = parent.recv()
    except EOFError:
        raise SynthesisError("synthesis worker died without a result") from None
    finally:
        parent.close()
        if proc.is_alive():
            proc.terminate()
        proc.join(5.0)
    if msg[0] == "error":
        raise SynthesisError(f"slycot sb10ad failed ({msg[1]}): {msg[2]}")
    return msg[1:]


@dataclass(frozen=True)
class SynthesisResult:
    """One axis' synthesis: norms (dimensionless), controller in V/um (continuous)."""

    gamma_opt: float
    gamma: float
    achieved_norm: float
    peak_frequency_rad_s: float
    controller: ModalSystem
    zeros: np.ndarray
    poles: np.ndarray
    gain: float
    rcond: np.ndarray
    elapsed_s: float

    @property
    def controller_si(self) -> ModalSystem:
        """The controller in V/m."""
        return self.controller.scaled(1e6)


def _zpk(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: float
         ) -> tuple[np.ndarray, np.ndarray, float]:
    """Zeros (finite eigenvalues of the Rosenbrock pencil), poles and high-frequency gain."""
    n = a.shape[0]
    poles = np.linalg.eigvals(a)
    mat = np.block([[a, b.reshape(n, 1)], [c.reshape(1, n), np.array([[d]])]])
    e = np.zeros((n + 1, n + 1))
    e[:n, :n] = np.eye(n)
    with np.errstate(all="ignore"):
        z = scipy.linalg.eigvals(mat, e)
    z = z[np.isfinite(z)]
    z = z[np.abs(z) < 1e3 * max(np.max(np.abs(poles), initial=1.0), 1.0)]
    # gain from the response at a frequency away from poles and zeros
    s0 = 1j * (1.0 + np.max(np.abs(np.concatenate([poles, z])), initial=1.0))
    h = (c @ np.linalg.solve(s0 * np.eye(n) - a, b) + d) if n else d
    k = h * np.prod(s0 - poles) / np.prod(s0 - z)
    return np.sort_complex(z), np.sort_complex(poles), float(np.real(k))


def synthesize(plant_num: Sequence[float], plant_den: Sequence[float], weights: Weights,
               gamma_factor: float = 1.002, time_limit_s: float = 60.0,
               gamma: float | None = None) -> SynthesisResult:
    """Mixed-sensitivity controller for the plant num/den (um per V, descending powers of s).

    gamma = gamma_factor * gamma_opt unless an absolute `gamma` is given. Raises
    SynthesisError if slycot fails, the closed loop is unstable or the achieved norm
    (dense grid, 1e-4..1e9 rad/s) exceeds gamma by more than 1 %; TimeoutError if the
    synthesis takes longer than time_limit_s.
    """
    if not (math.isfinite(gamma_factor) and gamma_factor >= 1.0):
        raise ValueError(f"gamma_factor must be >= 1, got {gamma_factor}")
    t0 = time.perf_counter()
    p = generalized_plant(plant_num, plant_den, weights)
    gopt, g, (ak, bk, ck, dk), rcond = _run_limited(p, gamma_factor, gamma, time_limit_s)
    norm, wpk, re_max = closed_loop_norm(p, (ak, bk, ck, dk))
    if not re_max < 0:
        raise SynthesisError(
            f"closed loop is not stable (pole with real part {re_max:.3g} rad/s) at gamma {g:.6g}")
    if not norm <= g * (1.0 + NORM_RTOL):
        raise SynthesisError(
            f"achieved closed-loop norm {norm:.6g} at {wpk:.4g} rad/s exceeds gamma {g:.6g} "
            f"by more than {100 * NORM_RTOL:g} % (numerically broken controller; "
            "raise gamma_factor)")
    ctrl = modal_from_ss(ak, bk.ravel(), ck.ravel(), float(dk[0, 0]))
    z, pl, k = _zpk(ak, bk.ravel(), ck.ravel(), float(dk[0, 0]))
    return SynthesisResult(gopt, g, norm, wpk, ctrl, z, pl, k, rcond,
                           time.perf_counter() - t0)


def _fmt(v: float) -> str:
    return repr(float(v))


def _roots_text(r: np.ndarray) -> str:
    items = []
    for x in r:
        if abs(x.imag) <= _REAL_RTOL * max(abs(x), 1.0):
            items.append(f"{x.real:.6g}")
        elif x.imag > 0:
            items.append(f"[{x.real:.6g}, {x.imag:.6g}]")
    return "[" + ", ".join(items) + "]"


def write_controller_file(results: Mapping[str, SynthesisResult], path: str | Path,
                          description: str = "synthesised H-infinity controllers") -> Path:
    """Write the controllers (`input_unit: um`, `form: ss`, modal realisation, full precision).

    The file is written atomically (temporary file in the same directory, then rename);
    `mill_control.hinf.load_controller_file` reads it back. Returns the path.
    """
    path = Path(path)
    lines = [
        "# Written by mill_control.synthesis.write_controller_file.",
        f"description: {_yaml_str(description)}",
        "input_unit: um",
        "output_unit: V",
        "axes:",
    ]
    for ax in sorted(results):
        if ax not in ("x", "y", "z"):
            raise ValueError(f"unknown axis {ax!r} (x, y or z)")
        r = results[ax]
        a, b, c, d = r.controller.to_ss()
        lines += [
            f"  # {ax}: gamma_opt {r.gamma_opt:.8g}, gamma {r.gamma:.8g}, "
            f"achieved {r.achieved_norm:.8g}",
            f"  #    zeros {_roots_text(r.zeros)}",
            f"  #    poles {_roots_text(r.poles)}, gain {r.gain:.6g}",
            f"  {ax}:",
            "    form: ss",
            "    a: [" + ", ".join("[" + ", ".join(_fmt(v) for v in row) + "]" for row in a)
            + "]",
            "    b: [" + ", ".join(_fmt(v) for v in b[:, 0]) + "]",
            "    c: [" + ", ".join(_fmt(v) for v in c[0]) + "]",
            f"    d: {_fmt(d[0, 0])}",
        ]
    return write_text_atomic(path, "\n".join(lines) + "\n")


def _yaml_str(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"').replace("\n", " ") + '"'
