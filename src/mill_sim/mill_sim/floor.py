"""The floor under a periodic disturbance: how small a bounded input can make the contour
error of a path, for any machine model and any tones.

A tone added after the plant (position, m) is cancelled exactly by an axis whose command
can afford it (the volts its amplitude needs at |G(jw)|, on top of the input the path
needs). Where it cannot, the best input knows the disturbance in advance and is bounded by
the command limit: per period of the disturbance, the bounded least-squares input of the
ZOH plant in periodic steady state (`scipy.optimize.lsq_linear` over the plant's periodic
pulse responses, one held step per tick), around the input the path needs there (the
plant inverted on the path, `path_input_v`), solved at `BIAS_POINTS` biases over the
path's range and interpolated (cubic spline). The contour error is the residual normal to
the path: Ec^2 = sum_i (1 - t_i^2) e_i^2 with t the unit tangent, averaged over the path
(exact when at most one axis is left with a residual, as when only Z saturates; the cross
terms of two such axes are left out). Tones share one period where they are harmonics of a
common fundamental whose period is at most `MAX_COMMON_PERIOD_S` (the strongest tone's, or
a submultiple of it: 50 and 130 rad/s are harmonics 5 and 13 of 10 rad/s), their phases as
measured, so the volts their peaks need together count; tones without one are grouped by
harmonics of the strongest left, each group solved on its own period, the groups added in
quadrature (an approximation: where each group alone is affordable and together they are
not, it gives 0).

A run starts from rest: the machine still at the path's start and the tones at their phase
of tick 0, so the first tick's error is the disturbance itself and an axis whose command
saturates takes some ticks to meet the tone. `Floor.from_rest_um` is the floor of such a
run: over its first `START_WINDOW_S` the bounded least-squares inputs of the three axes
together from rest (the plants' pulse responses from rest, lower triangular), minimising
the exact contour error |(I - t t^T) e|^2 of each tick (a residual along the path is not
contour error: where the axes' errors are alike, as under one tone on every axis, most of
it lies along the path), the periodic floor after it. It is the floor a run's Ec is held
against; `contour_um` is the floor in steady state (the start left out, the same for any
phase). The two parts differ in the cross terms: where the start's joint solve uses them
to trade one axis' residual for another's, from rest can come out a little below steady.

`examples/disturbance_floor.py` is the shipped case (Z, 100 um at 75 rad/s).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from mill_common.contract import AXES
from mill_common.machine import AxisModel, MachineModel
from mill_plant.ident_tones import harmonic_number

__all__ = ["BIAS_POINTS", "START_WINDOW_S", "ToneSpec", "AxisFloor", "Floor",
           "periodic_pulses", "periodic_optimum_m", "pulses_from_rest", "start_from_rest_m",
           "path_input_v", "tone_signal_m", "contour_floor", "tones_of_terms",
           "path_arrays"]

BIAS_POINTS = 5  # biases over the path's range where the periodic optimum is solved
BVLS_MAX_STEPS = 256  # periods of more steps are solved by lsq_linear's "trf", not "bvls"
MAX_COMMON_PERIOD_S = 1.0  # the longest common period of several tones solved as one (s)
START_WINDOW_S = 0.15  # the start of a run solved from rest (s): the tones met by then
ALONG_WEIGHT = 1e-3  # the start's residual along the path, beside its contour error
UM = 1e6


@dataclass(frozen=True)
class ToneSpec:
    """A tone: frequency (rad/s), per-axis amplitude (m) and phase (rad)."""

    frequency_rad_s: float
    amplitude_m: tuple[float, float, float]
    phase_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class AxisFloor:
    """One axis: the volts cancelling its tones would need, the periodic optimum at rest
    and at the path's largest input (um), that input (V), the run's RMS in steady state and
    from rest (um)."""

    cancel_v: float
    at_rest_um: float
    at_extreme_um: float
    extreme_bias_v: float
    rms_um: float
    from_rest_rms_um: float


@dataclass(frozen=True)
class Floor:
    """The floor of a plant on a path under tones (um): in steady state and from rest."""

    contour_um: float
    axes: dict[str, AxisFloor]
    from_rest_um: float


def periodic_pulses(model: AxisModel, period_s: float, steps: int) -> np.ndarray:
    """(steps, steps) m/V: the output at t_k = k h, h = period/steps, in periodic steady
    state, per volt held over [t_j, t_j + h) of every period (exact ZOH). Time-invariant
    and periodic: column j is column 0 turned by j steps (a circulant matrix)."""
    a, b, c, _ = model.continuous().discretize(period_s / steps, "zoh").to_ss()
    n = a.shape[0]
    x = np.linalg.solve(np.eye(n) - np.linalg.matrix_power(a, steps),  # the pulse of step
                        np.linalg.matrix_power(a, steps - 1) @ b[:, 0])  # 0 at t_0, periodic
    first = np.empty(steps)
    for k in range(steps):
        first[k] = float(c[0] @ x)
        x = a @ x + (b[:, 0] if k == 0 else 0.0)
    return np.column_stack([np.roll(first, j) for j in range(steps)])


def periodic_optimum_m(pulses: np.ndarray, disturbance_m: np.ndarray, bias_v: float,
                       limit_v: float) -> float:
    """RMS of y + d (m) over one period (d per step) for the best input in [-limit, limit]
    around `bias_v` (the bias's own output is the path's, not an error)."""
    from scipy.optimize import lsq_linear

    d = np.asarray(disturbance_m, float)
    bounds = (-limit_v - bias_v, limit_v - bias_v)
    if len(d) <= BVLS_MAX_STEPS:
        r = lsq_linear(pulses * UM, -d * UM, bounds=bounds, method="bvls", tol=1e-12)
    else:  # the active set's steps grow with the period: the trust region is far faster
        r = lsq_linear(pulses * UM, -d * UM, bounds=bounds, method="trf", tol=1e-10)
    res = pulses @ r.x + d
    return float(np.sqrt(np.mean(res * res)))


def pulses_from_rest(model: AxisModel, rate_hz: float, steps: int) -> np.ndarray:
    """(steps, steps) m/V: the output at tick k from rest per volt held over tick j <= k
    (exact ZOH; lower triangular Toeplitz of the Markov parameters, D on the diagonal)."""
    from scipy.linalg import toeplitz

    a, b, c, dd = model.discrete(rate_hz).to_ss()
    h = np.empty(steps)
    h[0] = float(dd[0, 0])
    x = b[:, 0].copy()
    for k in range(1, steps):
        h[k] = float(c[0] @ x)
        x = a @ x
    return toeplitz(h, np.zeros(steps))


def tone_signal_m(tones: Sequence[ToneSpec], i: int, t_s: np.ndarray) -> np.ndarray:
    """The tones' sum on axis `i` at times `t_s` (m): amplitude sin(w t + phase)."""
    d = np.zeros(len(t_s))
    for t in tones:
        d += t.amplitude_m[i] * np.sin(t.frequency_rad_s * t_s + t.phase_rad[i])
    return d


def start_from_rest_m(plant: MachineModel, d_m: np.ndarray, bias_v: np.ndarray,
                      tangent: np.ndarray, rate_hz: float) -> np.ndarray:
    """The residual y + d per tick and axis ((steps, 3), m) of the first ticks of a run from
    rest for the bounded inputs of the three axes together that minimise the contour error
    sum_k |(I - t_k t_k^T)(y_k + d_k)|^2 (`d_m`, `bias_v`, `tangent`: (steps, 3); the bias's
    own output is the path's). Together, not per axis: a residual along the path is not
    contour error, so one axis' error can be matched by another's."""
    from scipy.optimize import lsq_linear

    d = np.asarray(d_m, float)
    tan = np.asarray(tangent, float)
    steps = len(d)
    pulses = [pulses_from_rest(plant.axes[a], rate_hz, steps) for a in AXES]
    proj = np.eye(3)[None, :, :] - tan[:, :, None] * tan[:, None, :]  # (steps, 3, 3)
    # rows: the contour error's component i at tick k (block i), then the residual along
    # the path, weighted ALONG_WEIGHT (the projection alone is singular: any lag along the
    # path is free; the small weight picks the least of it and leaves Ec as it is);
    # columns: axis j's input at ticks 0 .. steps - 2 (the last one reaches no tick)
    m = np.vstack([np.block([[proj[:, i, j][:, None] * pulses[j][:, :-1] for j in range(3)]
                             for i in range(3)]),
                   ALONG_WEIGHT * np.hstack([tan[:, j][:, None] * pulses[j][:, :-1]
                                             for j in range(3)])])
    target = np.concatenate([*(np.einsum("kl,kl->k", proj[:, i, :], d) for i in range(3)),
                             ALONG_WEIGHT * np.einsum("kl,kl->k", tan, d)])
    lo, hi = [], []
    for j, a in enumerate(AXES):
        limit = plant.axes[a].command_limit_v
        b = np.asarray(bias_v, float)[:-1, j]
        lo.append(np.minimum(-limit - b, 0.0))  # where the path alone needs more than the
        hi.append(np.maximum(limit - b, 0.0))  # limit, it keeps what it needs
    # ill-conditioned (the pulses from rest of a slow axis grow like a ramp): the trust
    # region converges in tens of iterations where bvls' active set takes thousands
    r = lsq_linear(m * UM, -target * UM, bounds=(np.concatenate(lo), np.concatenate(hi)),
                   method="trf", tol=1e-12)
    u = r.x.reshape(3, steps - 1)
    return np.column_stack([pulses[j][:, :-1] @ u[j] for j in range(3)]) + d


def path_input_v(model: AxisModel, z_m: np.ndarray, rate_hz: float) -> np.ndarray:
    """The input (V per tick) whose ZOH response is the path z_m (m per tick): the discrete
    plant inverted, the relative degree as ticks of look-ahead. A zero on or outside the
    unit circle (the sampling zeros of a plant of relative degree 3 or more, as with a
    structural mode) cannot be inverted stably: its factor (q - z) is replaced by its gain
    at DC, (1 - z), and is one more tick of look-ahead (for a path far slower than the
    rate, the input it needs is the same to within the zero's phase lag)."""
    from scipy.signal import lfilter, ss2tf

    num, den = ss2tf(*model.discrete(rate_hz).to_ss())
    num = np.trim_zeros(num[0], "f")
    zeros = np.roots(num)
    outside = zeros[np.abs(zeros) >= 1.0]
    if len(outside):
        inside = zeros[np.abs(zeros) < 1.0]
        num = np.real(num[0] * np.prod(1.0 - outside) * np.poly(inside))
    lag = len(den) - len(num)
    ahead = np.concatenate([z_m[lag:], np.full(lag, z_m[-1])])
    return lfilter(den, num, ahead)


def _groups(tones: Sequence[ToneSpec]) -> list[tuple[float, list[tuple[int, ToneSpec]]]]:
    """Tones grouped by a common fundamental: [(fundamental rad/s, [(harmonic, tone)])]:
    one group when every tone is a harmonic of the strongest one's frequency divided by
    some n with a period of at most MAX_COMMON_PERIOD_S, else by harmonics of the
    strongest left."""
    rest = sorted(tones, key=lambda t: -max(t.amplitude_m))
    if not rest:
        return []
    w1 = rest[0].frequency_rad_s
    for n in range(1, max(1, int(MAX_COMMON_PERIOD_S * w1 / (2.0 * math.pi))) + 1):
        ks = [harmonic_number(t.frequency_rad_s, w1 / n) for t in rest]
        if all(k is not None for k in ks):
            return [(w1 / n, [(int(k), t) for k, t in zip(ks, rest)])]  # type: ignore[arg-type]
    out = []
    while rest:
        w1 = rest[0].frequency_rad_s
        group, left = [], []
        for t in rest:
            k = harmonic_number(t.frequency_rad_s, w1)
            if k is not None:
                group.append((k, t))
            else:
                left.append(t)
        out.append((w1, group))
        rest = left
    return out


def _axis_floor(model: AxisModel, i: int, tones: Sequence[ToneSpec], path_m: np.ndarray,
                rate_hz: float) -> tuple[AxisFloor, np.ndarray, np.ndarray]:
    """The axis' steady floor, its residual RMS per tick of the path (m) and the input the
    path needs (V per tick)."""
    limit = model.command_limit_v
    bias = path_input_v(model, path_m, rate_hz)
    g = model.continuous()
    mine = [t for t in tones if t.amplitude_m[i] > 0]
    cancel = sum(t.amplitude_m[i] / abs(complex(g.freqresp(np.array([t.frequency_rad_s]))[0]))
                 for t in mine)
    extreme = float(np.max(np.abs(bias))) if len(bias) else 0.0
    if not mine or cancel + extreme <= limit:
        return AxisFloor(cancel, 0.0, 0.0, extreme, 0.0, 0.0), np.zeros(len(path_m)), bias
    steady, e = _periodic_floor(model, i, mine, bias, rate_hz, cancel, extreme)
    return steady, e, bias


def _periodic_floor(model: AxisModel, i: int, mine: Sequence[ToneSpec], bias: np.ndarray,
                    rate_hz: float, cancel: float, extreme: float
                    ) -> tuple[AxisFloor, np.ndarray]:
    """The periodic floor of an axis whose tones the command cannot afford (`cancel` V
    beside the path's `extreme` V): the floor and its residual RMS per tick (m)."""
    from scipy.interpolate import CubicSpline

    limit = model.command_limit_v
    lo, hi = float(np.min(bias)), float(np.max(bias))
    grid = np.linspace(lo, hi, BIAS_POINTS) if hi > lo else np.array([lo])
    sq = np.zeros(len(bias))
    at_rest = at_extreme = 0.0
    for w1, group in _groups(mine):
        period = 2.0 * math.pi / w1
        steps = max(8, int(round(period * rate_hz)))
        tau = np.arange(steps) * period / steps
        d = np.zeros(steps)
        for k, t in group:
            d += t.amplitude_m[i] * np.sin(k * w1 * tau + t.phase_rad[i])
        pulses = periodic_pulses(model, period, steps)
        opt = np.array([periodic_optimum_m(pulses, d, b, limit) for b in grid])
        e = CubicSpline(grid, opt)(bias) if len(grid) > 1 else np.full(len(bias), opt[0])
        sq += e * e
        rest = periodic_optimum_m(pulses, d, 0.0, limit)
        at_rest = math.hypot(at_rest, rest)
        j = int(np.argmax(np.abs(grid)))
        at_extreme = math.hypot(at_extreme, float(opt[j]))
    rms = float(np.sqrt(np.mean(sq))) * UM
    return AxisFloor(cancel, at_rest * UM, at_extreme * UM, extreme, rms, rms), np.sqrt(sq)


def contour_floor(plant: MachineModel, position_m: np.ndarray, tangent: np.ndarray,
                  rate_hz: float, tones: Sequence[ToneSpec], from_rest: bool = True) -> Floor:
    """The Ec floor (um) of `plant` on a path (positions and unit tangents per tick, (n, 3))
    under `tones` (phases at tick 0), in steady state and from rest (see the module
    docstring; `from_rest=False`: the steady floor alone, the from-rest figures NaN)."""
    pos = np.asarray(position_m, float)
    tan = np.asarray(tangent, float)
    n = len(pos)
    steady: dict[str, AxisFloor] = {}
    e = np.zeros((n, 3))
    bias = np.zeros((n, 3))
    ec2 = np.zeros(n)
    for i, a in enumerate(AXES):
        steady[a], e[:, i], bias[:, i] = _axis_floor(plant.axes[a], i, tones, pos[:, i],
                                                     rate_hz)
        ec2 += (1.0 - tan[:, i] ** 2) * e[:, i] ** 2
    rest = e.copy()
    ec2_rest = ec2.copy()
    if not from_rest:
        rest[:], ec2_rest[:] = math.nan, math.nan
    else:
        start = min(n, max(1, int(math.ceil(START_WINDOW_S * rate_hz))))
        t = np.arange(start) / rate_hz
        d = np.column_stack([tone_signal_m(tones, i, t) for i in range(3)])
        if np.any(d):
            rest[:start] = start_from_rest_m(plant, d, bias[:start], tan[:start], rate_hz)
            r = rest[:start]
            ec2_rest[:start] = (np.sum(r * r, axis=1)
                                - np.einsum("ki,ki->k", r, tan[:start]) ** 2)
    axes = {a: replace(steady[a], from_rest_rms_um=float(np.sqrt(np.mean(rest[:, i] ** 2)))
                       * UM) for i, a in enumerate(AXES)}
    return Floor(float(np.sqrt(np.mean(ec2))) * UM, axes,
                 float(np.sqrt(np.mean(np.maximum(ec2_rest, 0.0)))) * UM)


def tones_of_terms(terms: Sequence[object], shift_s: float = 0.0) -> list[ToneSpec]:
    """The sinusoids among disturbance terms (`mill_plant.disturbance`) as tones, each on
    the axes it names, its phase advanced by `shift_s` (s) of its frequency (the phase at
    machine time `shift_s`); the other terms (noise, steps, ramps, cutting) are not tones."""
    from mill_plant.disturbance import Sinusoid

    return [ToneSpec(t.frequency_rad_s,
                     tuple(t.amplitude_m if a in t.axes else 0.0 for a in AXES),  # type: ignore[arg-type]
                     (t.phase_rad + t.frequency_rad_s * shift_s,) * 3)
            for t in terms if isinstance(t, Sinusoid)]


def path_arrays(trajectory: object, n_ticks: int) -> tuple[np.ndarray, np.ndarray]:
    """A scenario trajectory's setpoint positions (m) and unit tangents per tick, (n, 3)
    each: a sampled path's own, or a part program's sampled at ticks 0 .. n_ticks - 1."""
    from mill_trajectory.streaming import ProgramTrajectory

    if isinstance(trajectory, ProgramTrajectory):
        pos, _, _, tan, _ = trajectory.sample(np.arange(n_ticks))
        return np.asarray(pos), np.asarray(tan)
    return (np.asarray(trajectory.position),  # type: ignore[attr-defined]
            np.asarray(trajectory.tangent))  # type: ignore[attr-defined]
