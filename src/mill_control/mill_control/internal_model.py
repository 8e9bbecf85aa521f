"""Internal models of a known periodic disturbance, plugged into an LTI axis controller.

A disturbance at omega (rad/s) and its harmonics is rejected by putting its model in the
loop (internal-model principle): a resonator per harmonic h (discrete poles exactly at
e^{+-j h omega T}) and, for h = 0, an integrator. They act in series with the feedback
controller K (plug-in form u = K (1 + R) e): K cancels lightly damped plant poles, so a
resonator in parallel with K would see them and destabilise them; in series the loop is
L = G K (1 + R) and the resonators only see the complementary sensitivity T = GK/(1+GK).

Design of harmonic h (theta = h omega T, T the period): state zeta (complex, held as two
floats), zeta_{k+1} = e^{j theta} zeta_k + g e_k + g_w w_k, output Re zeta. With
g = mu e^{j (theta - arg T_h)} / |T_h| the closed-loop resonator poles move from the unit
circle to radius about 1 - mu/2 (convergence per tick), to first order in mu.

Under the command clamp (w = u_clamped - u_unclamped, V) each term needs anti-windup:
- h = 0 (integral action) and K itself: conditioning (Hanus): their state moves with the
  "realisable" error e + w / D, D the controller's feedthrough (K itself moves with the
  error e where that would leave it lightly damped: `hinf.conditioning_is_damped`);
- h >= 1: a saturation gradient. The bounded command that minimises the error of a
  periodic disturbance satisfies u = clip(u + alpha G* e) (G* the adjoint of the plant):
  the clipped-off part of the command is proportional to the plant-filtered error. With
  g_w = g / (alpha conj(G_h)) the resonator's equilibrium, g E_h + g_w W_h = 0, is that
  optimality condition at harmonic h. alpha = `saturation_gradient` / |G_1|^2 (V^2/m^2).
  Below the clamp w = 0 and the controller is the LTI K (1 + R) that the gate checks.
  Under a clamp that holds, w = u_c - K's output - D (e + sum of the resonators' outputs):
  the resonators feed back on themselves through D, x_{k+1} = (R - D g_w 1') x_k + ...,
  and where that matrix has a pole outside the unit circle (arg G_h far from arg T_h, a
  large D) the resonators run away as long as the clamp holds, which keeps it holding.
  `harmonic_anti_windup`: `gradient` (the above), `conditioning` (g_w = g / D: the
  resonators move with the realisable error e + w / D, as K does; contracting under the
  clamp where |arg T_h| < 90 deg, but in a lasting saturation the equilibrium is not the
  bounded optimum) or `auto` (per axis the gradient where its clamped loop contracts, else
  conditioning where that loop's radius is smaller: `clamped_radius`).

Several fundamentals (tones that are not harmonics of one another): the resonators of each
fundamental's harmonics in one bank (`design_bank`'s `also`), designed alike, alpha from
the first fundamental; integral action (h = 0) once.

Where K is not conditioned (a notch: the clamped controller would ring at the mode), the
error it starts with is faded in over `START_FADE_S` (raised cosine: the law sees
e_k - e_0 (1 + cos(pi k / N)) / 2 for k < N) instead of stepped into: a step of the error
saturates the command, the unconditioned K winds up, and the saturated command excites the
mode that the loop cannot damp (a disturbance's tone is anywhere in its cycle when a run
starts). Once the fade is over the law is the LTI K (1 + R).

Units: error in m, command in V, frequencies rad/s.
"""

from __future__ import annotations

import cmath
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mill_common.lti import Block, ModalSystem, series
from mill_control.hinf import conditioning_is_damped

__all__ = ["InternalModelSpec", "ContourModelSpec", "ResonatorBank", "PlugInController",
           "AdaptivePlugInController", "ReferenceCrossCoupling", "design_bank",
           "complementary_sensitivity", "clamped_radius", "HARMONIC_ANTI_WINDUP",
           "start_fade"]

# Controller and resonators share the period when their dt agree to this (relative).
_DT_RTOL = 1e-12
# `harmonic_anti_windup`: the resonators' (h >= 1) anti-windup under the clamp
HARMONIC_ANTI_WINDUP = ("gradient", "conditioning", "auto")
# The start's error faded in over this (s) where K is not conditioned (see the docstring).
START_FADE_S = 0.03


def start_fade(n_ticks: int) -> tuple[float, ...]:
    """The share of the starting error taken out at ticks 0..n_ticks-1 (1 down to ~0)."""
    return tuple(0.5 * (1.0 + math.cos(math.pi * k / n_ticks)) for k in range(n_ticks))


@dataclass(frozen=True)
class InternalModelSpec:
    """What a scenario states: the disturbance frequency and, per axis, the harmonics;
    `also`: further fundamentals (rad/s), each with its harmonics (>= 1) per axis."""

    frequency_rad_s: float  # the fundamental
    harmonics: dict[str, tuple[int, ...]]  # per axis; 0 = integral action
    convergence: float = 0.05  # mu of the harmonics (closed-loop radius about 1 - mu/2)
    integral_convergence: float = 0.01  # mu of h = 0
    saturation_gradient: float = 30.0  # alpha |G_1|^2 of the clamp's gradient anti-windup
    adaptive_band_rad_s: tuple[float, float] | None = None  # track the frequency in this band
    also: tuple[tuple[float, dict[str, tuple[int, ...]]], ...] = ()
    harmonic_anti_windup: str = "gradient"  # one of HARMONIC_ANTI_WINDUP

    @property
    def frequencies_rad_s(self) -> tuple[float, ...]:
        """Every fundamental, the first one first."""
        return (self.frequency_rad_s, *(w for w, _ in self.also))

    def further(self, axis: str) -> tuple[tuple[float, tuple[int, ...]], ...]:
        """The further fundamentals of `axis` that have harmonics there."""
        return tuple((w, hs[axis]) for w, hs in self.also if hs.get(axis))


@dataclass(frozen=True)
class ResonatorBank:
    """Per harmonic: (harmonic, cos theta, sin theta, g, g_w); g, g_w complex (h = 0: real)."""

    terms: tuple[tuple[int, float, float, complex, complex], ...]
    dt: float

    def system(self) -> ModalSystem:
        """1 + R as a discrete ModalSystem (the plug-in's linear part, e -> K's input)."""
        blocks = []
        for h, c, s, g, _ in self.terms:
            if h == 0:
                blocks.append(Block(np.array([[1.0]]), np.array([g.real]), np.array([1.0])))
            else:
                blocks.append(Block(np.array([[c, -s], [s, c]]), np.array([g.real, g.imag]),
                                    np.array([1.0, 0.0])))
        return ModalSystem(tuple(blocks), 1.0, self.dt)


def complementary_sensitivity(plant: ModalSystem, ctrl: ModalSystem, w: float) -> complex:
    """T = GK / (1 + GK) of the discrete loop at w (rad/s)."""
    lw = complex(plant.freqresp(np.array([w]))[0] * ctrl.freqresp(np.array([w]))[0])
    return lw / (1.0 + lw)


def clamped_radius(terms: Sequence[tuple[int, float, float, complex, complex]],
                   ctrl: ModalSystem) -> float:
    """The spectral radius of the loop under a clamp that holds (see the module docstring):
    the resonators, R - D g_w 1', and where K is not conditioned (`conditioning_is_damped`
    false) K's state too, which then moves with e + the resonators' outputs. Above 1 they
    run away while the clamp holds."""
    d = float(ctrl.d)
    n = sum(1 if h == 0 else 2 for h, *_ in terms)
    if not n:
        return 0.0
    r = np.zeros((n, n))
    gw = np.zeros(n)
    out = np.zeros(n)
    i = 0
    for h, c, s, _, w in terms:
        if h == 0:
            r[i, i], gw[i], out[i] = 1.0, w.real, 1.0
            i += 1
        else:
            r[i:i + 2, i:i + 2] = [[c, -s], [s, c]]
            gw[i:i + 2], out[i] = (w.real, w.imag), 1.0
            i += 2
    a = r - d * np.outer(gw, out)
    if d != 0.0 and conditioning_is_damped(ctrl) or ctrl.order == 0:
        return float(np.max(np.abs(np.linalg.eigvals(a))))
    ak, bk, ck, _ = ctrl.to_ss()  # K moves with e + 1'x; w = u_c - C x_K - D (e + 1'x)
    full = np.block([[ak, np.outer(bk[:, 0], out)], [-np.outer(gw, ck[0]), a]])
    return float(np.max(np.abs(np.linalg.eigvals(full))))


def design_bank(plant: ModalSystem, ctrl: ModalSystem, frequency_rad_s: float,
                harmonics: Sequence[int], convergence: float, integral_convergence: float,
                saturation_gradient: float,
                also: Sequence[tuple[float, Sequence[int]]] = (),
                harmonic_anti_windup: str = "gradient") -> ResonatorBank:
    """The resonators of one axis for the discrete plant (ZOH, m/V) and controller (V/m):
    the harmonics of `frequency_rad_s` and of each further fundamental in `also`
    ((rad/s, harmonics >= 1) pairs); `harmonic_anti_windup` one of HARMONIC_ANTI_WINDUP."""
    dt = float(ctrl.dt)  # type: ignore[arg-type]
    if harmonic_anti_windup not in HARMONIC_ANTI_WINDUP:
        raise ValueError(f"internal model: harmonic_anti_windup must be one of "
                         f"{', '.join(HARMONIC_ANTI_WINDUP)}, got {harmonic_anti_windup!r}")
    models = [(frequency_rad_s, list(harmonics))] + [(w, list(hs)) for w, hs in also]
    for w1, hs in models:
        if not (math.isfinite(w1) and 0 < w1):
            raise ValueError(f"internal model: frequency must be positive, got {w1}")
        top = max(hs, default=0)
        if top * w1 * dt >= math.pi:
            raise ValueError(f"internal model: harmonic {top} of {w1:g} rad/s is at or above "
                             f"the Nyquist frequency {math.pi / dt:g} rad/s")
        if len(set(hs)) != len(hs) or any(h < 0 for h in hs):
            raise ValueError(f"internal model: harmonics must be distinct integers >= 0, got "
                             f"{list(hs)}")
    if any(0 in hs for _, hs in models[1:]):
        raise ValueError("internal model: integral action (harmonic 0) belongs to the first "
                         "fundamental")
    lines = sorted(h * w1 for w1, hs in models for h in hs if h)
    if any(b - a <= 1e-6 * b for a, b in zip(lines, lines[1:])):
        raise ValueError(f"internal model: two resonators at one frequency "
                         f"({', '.join(f'{w:g}' for w in lines)} rad/s)")
    d = float(ctrl.d)
    g1 = complex(plant.freqresp(np.array([frequency_rad_s]))[0])
    alpha = saturation_gradient / abs(g1) ** 2
    terms = []
    conditioned = []
    for w1, hs in models:
        for h in sorted(hs):
            theta = h * w1 * dt
            if h == 0:
                t0 = complementary_sensitivity(plant, ctrl, 0.0).real
                g = complex(integral_convergence / t0)
                gw = g / d if d != 0.0 else 0j
            else:
                th = complementary_sensitivity(plant, ctrl, h * w1)
                g = convergence * cmath.exp(1j * (theta - cmath.phase(th))) / abs(th)
                gh = complex(plant.freqresp(np.array([h * w1]))[0])
                gw = g / (alpha * gh.conjugate())
            terms.append((h, math.cos(theta), math.sin(theta), g, gw))
            conditioned.append((h, math.cos(theta), math.sin(theta), g,
                                g / d if h and d != 0.0 else gw))
    if harmonic_anti_windup == "conditioning":
        terms = conditioned
    elif harmonic_anti_windup == "auto":
        grad = clamped_radius(terms, ctrl)
        if grad > 1.0 and clamped_radius(conditioned, ctrl) < grad:
            terms = conditioned
    return ResonatorBank(tuple(terms), dt)


class PlugInController:
    """K (1 + R) e plus a feedforward input, clamped, with the anti-windup above.

    step(error_m, feedforward_v) -> (command V, saturated): the interface of the other
    axis laws. `discrete` is the linear part K (1 + R) for the stability gate.
    """

    def __init__(self, ctrl: ModalSystem, bank: ResonatorBank, limit_v: float,
                 anti_windup: bool = True) -> None:
        if ctrl.dt is None or not math.isclose(ctrl.dt, bank.dt, rel_tol=_DT_RTOL):
            raise ValueError("plug-in: controller and resonators must share the period")
        self.limit_v = float(limit_v)
        self.anti_windup = bool(anti_windup)
        self.controller = ctrl  # K alone (the batch loop steps it as an array)
        self._k = ctrl.stepper()
        d = float(ctrl.d)
        # K conditioned (Hanus) unless that leaves it lightly damped while clamped
        self._d_inv = 1.0 / d if d != 0.0 and conditioning_is_damped(ctrl) else 0.0
        self._terms = [(h, c, s, g.real, g.imag, gw.real, gw.imag)
                       for h, c, s, g, gw in bank.terms]
        self._x = [0.0] * (2 * len(self._terms))
        self.discrete: ModalSystem = series(bank.system(), ctrl)
        # not conditioned while clamped: the starting error is faded in
        self.fade: tuple[float, ...] = (start_fade(round(START_FADE_S / ctrl.dt))
                                        if self.anti_windup and self._d_inv == 0.0 else ())
        self._tick = 0
        self._e0 = 0.0

    @property
    def order(self) -> int:
        return self._k.n + sum(1 if t[0] == 0 else 2 for t in self._terms)

    def reset(self) -> None:
        self._k.reset()
        self._x = [0.0] * len(self._x)
        self._tick = 0
        self._e0 = 0.0

    def step(self, error_m: float, feedforward_v: float = 0.0) -> tuple[float, bool]:
        k = self._tick
        if k < len(self.fade):
            if k == 0:
                self._e0 = error_m
            error_m = error_m - self._e0 * self.fade[k]
            self._tick = k + 1
        x = self._x
        ein = error_m
        for i in range(len(self._terms)):
            ein += x[2 * i]
        u = self._k.output(ein) + feedforward_v
        lim = self.limit_v
        if u != u:
            raise ValueError(f"controller output is NaN (error {error_m!r} m)")
        uc = lim if u > lim else (-lim if u < -lim else u)
        w = uc - u
        if w != 0.0 and self.anti_windup:
            self._k.update(ein + w * self._d_inv)
        else:
            self._k.update(ein)
            if not self.anti_windup:
                w = 0.0
        for i, (h, c, s, gr, gi, wr, wi) in enumerate(self._terms):
            x0, x1 = x[2 * i], x[2 * i + 1]
            if h == 0:
                x[2 * i] = x0 + gr * error_m + wr * w
            else:
                x[2 * i] = c * x0 - s * x1 + gr * error_m + wr * w
                x[2 * i + 1] = s * x0 + c * x1 + gi * error_m + wi * w
        return uc, w != 0.0 or uc != u


@dataclass(frozen=True)
class ContourModelSpec:
    """Cross-coupling by internal model: resonators on contour-error components."""

    harmonics: tuple[int, ...] = (1, 3)
    convergence: float = 0.03
    axes: tuple[str, ...] = ("x", "y")


class ReferenceCrossCoupling:
    """Internal model of the periodic contour error, fed back as a reference shift.

    For each listed axis i, resonators at the harmonics of omega act on the contour-error
    component eps_i and their sum c_i (m) is added to axis i's error (the axis then tracks
    r_i + c_i). Its fixed point makes eps_i vanish at those harmonics on every listed axis,
    i.e. the error of an axis that cannot follow (Z under the clamp) is turned into a lag
    along the path tangent by the others. Phase-compensated with each axis' complementary
    sensitivity (the map from a reference shift to its error), like the plug-in terms.

    step(contour) -> (c_x, c_y, c_z) in m; `laws` are the per-axis linear maps for the gate.
    """

    def __init__(self, loops: dict[str, tuple[ModalSystem, ModalSystem]],
                 frequency_rad_s: float, spec: ContourModelSpec, dt: float) -> None:
        self.spec = spec
        self._terms: list[tuple[int, float, float, float, float]] = []  # axis i, c, s, g
        blocks: dict[str, list[Block]] = {a: [] for a in ("x", "y", "z")}
        for a in spec.axes:
            plant, ctrl = loops[a]
            for h in spec.harmonics:
                if h < 1:
                    raise ValueError("contour internal model: harmonics must be >= 1")
                w = h * frequency_rad_s
                if w * dt >= math.pi:
                    raise ValueError(f"contour internal model: harmonic {h} is above Nyquist")
                th = _closed_loop_t(plant, ctrl, w)
                theta = w * dt
                g = spec.convergence * cmath.exp(1j * (theta - cmath.phase(th))) / abs(th)
                c, s = math.cos(theta), math.sin(theta)
                self._terms.append(("xyz".index(a), c, s, g.real, g.imag))
                blocks[a].append(Block(np.array([[c, -s], [s, c]]), np.array([g.real, g.imag]),
                                       np.array([1.0, 0.0])))
        self.laws = {a: ModalSystem(tuple(b), 0.0, dt) for a, b in blocks.items()}
        self._x = [0.0] * (2 * len(self._terms))

    def reset(self) -> None:
        self._x = [0.0] * len(self._x)

    def step(self, contour: Sequence[float]) -> tuple[float, float, float]:
        x = self._x
        out = [0.0, 0.0, 0.0]
        for n, (i, _, _, _, _) in enumerate(self._terms):
            out[i] += x[2 * n]
        for n, (i, c, s, gr, gi) in enumerate(self._terms):
            x0, x1 = x[2 * n], x[2 * n + 1]
            e = contour[i]
            x[2 * n] = c * x0 - s * x1 + gr * e
            x[2 * n + 1] = s * x0 + c * x1 + gi * e
        return out[0], out[1], out[2]


def _closed_loop_t(plant: ModalSystem, ctrl: ModalSystem, w: float) -> complex:
    """T of the loop at w; 1 where the controller has a pole on the unit circle (|L| = inf)."""
    try:
        with np.errstate(all="ignore"):
            lw = complex(plant.freqresp(np.array([w]))[0] * ctrl.freqresp(np.array([w]))[0])
    except np.linalg.LinAlgError:
        return 1.0 + 0j
    if not (math.isfinite(lw.real) and math.isfinite(lw.imag)) or abs(lw) > 1e12:
        return 1.0 + 0j
    return lw / (1.0 + lw)


class AdaptivePlugInController(PlugInController):
    """The plug-in with its internal-model frequency tracked online (the disturbance's
    frequency is not told): a FrequencyTracker on y - G_model(u) retunes the resonators
    (rotation and gains, interpolated from designs on a grid over the band) every tick.

    `observe(measured_m)` must be called with y_k before `step` (AxisLaw does); `discrete`
    is the loop at the initial frequency (the gate's; the band is checked in the tests).
    """

    _GRID = 241

    def __init__(self, ctrl: ModalSystem, plant: ModalSystem, spec: InternalModelSpec,
                 harmonics: Sequence[int], band_rad_s: tuple[float, float], limit_v: float,
                 anti_windup: bool = True) -> None:
        from mill_control.frequency_tracker import FrequencyTracker

        bank = design_bank(plant, ctrl, spec.frequency_rad_s, harmonics, spec.convergence,
                           spec.integral_convergence, spec.saturation_gradient,
                           harmonic_anti_windup=spec.harmonic_anti_windup)
        super().__init__(ctrl, bank, limit_v, anti_windup)
        lo, hi = band_rad_s
        self._grid = [lo + (hi - lo) * i / (self._GRID - 1) for i in range(self._GRID)]
        self._table = [[(h, c, s, g.real, g.imag, gw.real, gw.imag)
                        for h, c, s, g, gw in design_bank(
                            plant, ctrl, w, harmonics, spec.convergence,
                            spec.integral_convergence, spec.saturation_gradient,
                            harmonic_anti_windup=spec.harmonic_anti_windup).terms]
                       for w in self._grid]
        self.tracker = FrequencyTracker(plant, spec.frequency_rad_s, band_rad_s)
        self.frequency_rad_s = spec.frequency_rad_s

    def observe(self, measured_m: float) -> None:
        """y_k: update the frequency estimate and retune the resonators."""
        w = self.tracker.update(measured_m)
        self.frequency_rad_s = w
        grid = self._grid
        f = (w - grid[0]) / (grid[1] - grid[0])
        i = min(max(int(f), 0), len(grid) - 2)
        t = min(max(f - i, 0.0), 1.0)
        lo, hi = self._table[i], self._table[i + 1]
        self._terms = [(a[0], a[1] + t * (b[1] - a[1]), a[2] + t * (b[2] - a[2]),
                        a[3] + t * (b[3] - a[3]), a[4] + t * (b[4] - a[4]),
                        a[5] + t * (b[5] - a[5]), a[6] + t * (b[6] - a[6]))
                       for a, b in zip(lo, hi)]

    def step(self, error_m: float, feedforward_v: float = 0.0) -> tuple[float, bool]:
        u, sat = super().step(error_m, feedforward_v)
        self.tracker.applied(u)
        return u, sat
