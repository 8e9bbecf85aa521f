"""A stated rule for the H-infinity weights of an identified axis, and plants drawn from
its uncertainty (what commissioning designs and gates with).

The weights keep the source's form (chapter 3; `synthesis.Weights.from_params`): Ws =
(s/M + w0)/(s + w0 A), W2 = 1/max_control, Wt = (w0/M + s)/(A s + w0), with A = 0.01 and
M = 2 (the source's X and Z weights) and w0 the target crossover: the synthesised loop
crosses near w0 (the published loops: w0 120..160, crossovers 119..160 rad/s).

The crossover, as high as these allow (`crossover_candidates`, rad/s):
- delay: the sampling (the hold's half period and any tick of delay) costs at most 15 deg
  of phase there: w_c <= (pi/12) / ((1/2 + delay_ticks) T);
- band: the model is trusted where the experiments excited it: w_c <= w_band_max / 3;
- noise: the measured noise reaches the command through |K| ~ 1/|G| above the crossover:
  w_c no higher than where noise / |G(j w_c)| stays below 5 % of the command limit;
- modes: a lightly damped mode (damping ratio below 0.2) keeps the crossover out of
  [w_n / 3, 3 w_n] (the candidates step over that range, downwards);
- margins: the candidates go down by a factor 0.8 from the highest until the design
  passes the gate (phase margin >= 40 deg, modulus margin >= 0.5, on the identified model
  and on every plant drawn from its uncertainty).

`design_plant`: poles the data does not determine (slower than a tenth of the lowest
excited line: a near-integrator's pole, identified anywhere between 0 and there) are put at
that bound, so the controller does not cancel a pole at the origin; poles faster than 3 x
the highest line (an output-error fit of data no linear model explains, e.g. under
stick-slip friction, can put an undamped pair anywhere up there, which leaves the
synthesis ill-conditioned) are dropped with their DC gain kept; the model is the same over
the band.

`sample_plants`: each pole and zero moved by a normal draw of its standard deviation, at
least `floor_rel` and at most CAP_REL of its magnitude (a root the data does not determine
has a standard deviation larger than itself; conjugate pairs together, their real part
relative to the real part: a lightly damped pair's damping moves by that share of
itself), the gain at the
band's geometric centre scaled by a normal draw of `floor_rel`. Units: m/V, rad/s.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from mill_control.synthesis import Weights

CAP_REL = 0.25  # the largest standard deviation of a sampled root, relative to it
FAST_POLE_RATIO = 3.0  # poles above this x the highest excited line: not determined

__all__ = ["DesignRule", "design_weights", "crossover_candidates", "design_plant",
           "synthesis_plant", "sample_plants", "lightly_damped_modes"]


@dataclass(frozen=True)
class DesignRule:
    """The rule's constants (see the module docstring)."""

    a: float = 0.01
    m: float = 2.0
    delay_phase_deg: float = 15.0
    band_ratio: float = 3.0
    noise_command_fraction: float = 0.05
    mode_damping: float = 0.2
    mode_ratio: float = 2.0
    step: float = 0.8
    min_crossover_rad_s: float = 5.0
    min_phase_margin_deg: float = 40.0
    min_modulus_margin: float = 0.5


def design_weights(crossover_rad_s: float, max_control_v: float,
                   rule: DesignRule | None = None) -> Weights:
    """The mixed-sensitivity weights of the rule for a target crossover (error in um)."""
    r = rule or DesignRule()
    return Weights.from_params(r.a, r.m, crossover_rad_s, max_control_v)


def lightly_damped_modes(poles: ArrayLike, damping: float) -> list[float]:
    """Natural frequencies (rad/s) of the pole pairs with damping ratio below `damping`."""
    out = []
    for q in np.atleast_1d(np.asarray(poles, complex)):
        p = complex(q)
        if p.imag > 0 and -p.real / abs(p) < damping:
            out.append(abs(p))
    return sorted(out)


def crossover_limits(frf_at: Callable[[np.ndarray], np.ndarray], rate_hz: float, delay_ticks: int,
                     band_max_rad_s: float, noise_m: float, limit_v: float,
                     rule: DesignRule | None = None) -> dict[str, float]:
    """The upper limits of the crossover (rad/s) by delay, band and noise; `frf_at(w)`
    gives |G(jw)| (m/V) of the identified plant."""
    r = rule or DesignRule()
    dt = 1.0 / rate_hz
    delay = math.radians(r.delay_phase_deg) / ((0.5 + delay_ticks) * dt)
    band = band_max_rad_s / r.band_ratio
    noise = math.inf
    if noise_m > 0:
        w = np.geomspace(1.0, math.pi * rate_hz, 400)
        ok = noise_m / np.maximum(np.abs(frf_at(w)), 1e-300) <= (
            r.noise_command_fraction * limit_v)
        noise = float(w[ok][-1]) if ok.any() and ok[0] else float(w[0])
    return {"delay": delay, "band": band, "noise": noise}


def crossover_candidates(limits: dict[str, float], modes_rad_s: Sequence[float],
                         rule: DesignRule | None = None) -> Iterator[float]:
    """Candidate crossovers (rad/s), highest first: the smallest limit, then down by
    `step`, never inside a lightly damped mode's [w_n / ratio, ratio w_n]."""
    r = rule or DesignRule()
    w = min(limits.values())
    while w >= r.min_crossover_rad_s:
        inside = [wn for wn in modes_rad_s if wn / r.mode_ratio < w < wn * r.mode_ratio]
        if inside:
            w = min(inside) / r.mode_ratio
            continue
        yield w
        w *= r.step


def design_plant(num: ArrayLike, den: ArrayLike, band_min_rad_s: float,
                 band_max_rad_s: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """num/den (descending, m/V) with poles slower than band_min / 10 put at that bound and
    (with `band_max_rad_s`) poles faster than FAST_POLE_RATIO x band_max dropped, the DC
    gain kept (neither is determined by the data)."""
    lo = band_min_rad_s / 10.0
    num = np.asarray(num, float)
    den = np.asarray(den, float)
    poles = np.roots(den)
    moved = np.array([p if abs(p) >= lo else (-lo if abs(p.imag) == 0 else p * lo / abs(p))
                      for p in poles])
    lead = float(den[0])
    if band_max_rad_s is not None:
        fast = np.abs(moved) > FAST_POLE_RATIO * band_max_rad_s
        n_zeros = len(np.trim_zeros(num, "f")) - 1
        keep = moved[~fast]
        if fast.any() and len(keep) > n_zeros:  # stays proper
            lead *= float(np.real(np.prod(-moved[fast])))  # the dropped poles' DC gain
            moved = keep
    return num.copy(), np.real(np.poly(moved)) * lead


def synthesis_plant(num: ArrayLike, den: ArrayLike, crossover_rad_s: float,
                    rule: DesignRule | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The plant the weights are applied to: lightly damped pole pairs (damping ratio below
    the rule's `mode_damping`) well inside the loop's band (below crossover / mode_ratio)
    given that damping ratio at their natural frequency, the numerator rescaled to keep
    the DC gain. Mixed-sensitivity synthesis cancels a stable plant pole with a controller
    zero: inside the band that leaves a lightly damped mode undamped where the loop could
    damp it (here it does); above the crossover the cancellation (a notch) is kept."""
    r = rule or DesignRule()
    num = np.asarray(num, float)
    den = np.asarray(den, float)
    poles = np.roots(den)
    out = []
    for p in poles:
        zeta = -p.real / abs(p) if abs(p) > 0 else 1.0
        if p.imag != 0 and zeta < r.mode_damping and abs(p) * r.mode_ratio < crossover_rad_s:
            wn = abs(p)
            p = complex(-r.mode_damping * wn, np.sign(p.imag) * wn * math.sqrt(
                1.0 - r.mode_damping ** 2))
        out.append(p)
    new = np.real(np.poly(out)) * float(den[0])
    k = float(np.polyval(den, 0.0) / np.polyval(new, 0.0)) if np.polyval(new, 0.0) else 1.0
    return num / k, new


def _perturbed(roots: np.ndarray, sigma: np.ndarray, floor_rel: float,
               rng: np.random.Generator) -> np.ndarray:
    out = []
    done = set()
    for i, r in enumerate(roots):
        if i in done:
            continue
        s = min(max(abs(complex(sigma[i])), floor_rel * abs(r)), CAP_REL * abs(r))
        if abs(r.imag) > 0:
            j = next((k for k in range(len(roots)) if k != i and k not in done
                      and abs(roots[k] - np.conj(r)) <= 1e-9 * max(abs(r), 1.0)), None)
            # the real part (the damping) relative to itself: a lightly damped pair's
            # floor is a share of its damping, not of its frequency
            sr = min(max(abs(complex(sigma[i])), floor_rel * abs(r.real)), CAP_REL * abs(r.real))
            q = r + complex(rng.normal(0.0, sr), rng.normal(0.0, s))
            out += [q, np.conj(q)]
            done.add(i)
            if j is not None:
                done.add(j)
        else:
            out.append(complex(r.real + rng.normal(0.0, s)))
            done.add(i)
    return np.array(out)


def sample_plants(num: ArrayLike, den: ArrayLike, pole_sigma: ArrayLike,
                  zero_sigma: ArrayLike, w_ref: float, samples: int,
                  rng: np.random.Generator, floor_rel: float = 0.02
                  ) -> list[tuple[np.ndarray, np.ndarray]]:
    """`samples` plants (num, den, m/V) drawn around num/den (see the module docstring);
    every sample keeps its poles in the left half-plane (reflected)."""
    num = np.asarray(np.trim_zeros(np.asarray(num, float).tolist(), "f"), float)
    den = np.asarray(np.trim_zeros(np.asarray(den, float).tolist(), "f"), float)
    poles, zeros = np.roots(den), np.roots(num)
    ps = np.atleast_1d(np.asarray(pole_sigma, complex))
    zs = np.atleast_1d(np.asarray(zero_sigma, complex))
    ps = ps if len(ps) == len(poles) else np.zeros(len(poles), complex)
    zs = zs if len(zs) == len(zeros) else np.zeros(len(zeros), complex)
    s0 = 1j * w_ref
    g0 = np.polyval(num, s0) / np.polyval(den, s0)
    out = []
    for _ in range(samples):
        p = _perturbed(poles, ps, floor_rel, rng)
        p = -np.abs(p.real) + 1j * p.imag
        z = _perturbed(zeros, zs, floor_rel, rng) if len(zeros) else zeros
        dn = np.real(np.poly(p))
        nm = np.real(np.poly(z)) if len(z) else np.ones(1)
        g = np.polyval(nm, s0) / np.polyval(dn, s0)
        k = abs(g0) / abs(g) * (1.0 + rng.normal(0.0, floor_rel))
        sign = 1.0 if (np.polyval(nm, s0) / np.polyval(dn, s0) / g0).real >= 0 else -1.0
        out.append((sign * k * nm, dn))
    return out
