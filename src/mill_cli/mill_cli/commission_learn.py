"""Commissioning, the data side: experiments designed from the data so far, and what the
records say (holding law, probe, identification, coupling, disturbance).

Every function here gets the records of experiments (arrays) and the machine's interface
(rate, command limits: what a drive's configuration states), never a model of the
machine: `run(experiment)` is the only way to the machine (`Session.run` in
`mill_cli.commission`). Units: SI (V, m, s, rad/s).

- `listen`: the axes held by the ladder's smallest gain: the disturbance's tones
  (`mill_plant.ident_tones.find_tones`), which every later record is cleaned of;
- `holding_law`: step tests raising a P gain per axis (`mill_control.holding`);
- `probe`: per axis a short multisine of low amplitude on odd harmonics of a short period
  (`probe_harmonics`: every one at low frequency, then 3 % apart), its amplitude bounded by
  the holding law (a P loop moves the axis by at most about 1.5 / kp per volt): the plant's
  response over the band from one period (`frf_with_transient`), its signal-to-noise per
  line, and its resonances;
- `multisines`: the identification and verification signals, all axes at once on
  interleaved lines (`allocate_lines`), log-spaced from 2 pi / period to a eighth of the
  rate, every harmonic within +-15 % of a resonance the probe found, the amplitudes shaped
  from the probe (`shape_lines`) to the working range and command budget; where the probe
  says nothing (below its reliable lines) the holding law's bound (or, with `--prior`, the
  prior model) stands in;
- `identify_axes`: the 3x3 response (`ident_mimo`), per axis the order
  (`ident_order.order_search`) and the output-error model of that order with its
  uncertainties (`identification.identify`); lines whose response differs between the
  identification and verification amplitudes (friction) are left out of the order search,
  and the frequency-domain fit of the other lines replaces an output-error model that fits
  them worse (`ident_linearity`);
- `disturbance`: the quiet hold minus the identified model's response to the applied
  command: the tones (frequency, amplitude per axis) and the noise left.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from mill_cli.commission_experiments import (
    excitation_experiment,
    hold_experiment,
    step_experiment,
)
from mill_cli.commission_plan import Plan
from mill_common.console import log
from mill_common.contract import AXES
from mill_common.excitation import (
    Multisine,
    allocate_lines,
    probe_harmonics,
    schroeder_phases,
    shape_lines,
)
from mill_control.holding import HoldSearch, step_figures
from mill_plant.ident_tones import Tone, find_tones, fit_tones, line_columns, smooth_basis
from mill_sim.machine_runner import Experiment, Interface, Record

__all__ = ["Run", "listen", "holding_law", "ProbeResult", "probe", "multisines",
           "AxisIdent", "identify_axes", "Disturbance", "disturbance", "clean"]

Run = Callable[[Experiment], Record]
TONE_FLOOR_M = 0.05e-6  # the smallest tone amplitude reported (m)
LOOP_PEAK = 1.5  # the bound on |T| of a holding loop accepted by the ladder
RELIABLE_SNR = 10.0  # a probe line is measured where its signal is this far above noise
RESONANCE_RATIO = 2.0  # a probe line this far above its neighbours' mean is a resonance
RESONANCE_NEIGHBOURS = 3  # lines each side judged
DENSE_BAND = 0.15  # +- this (relative) around a resonance: every harmonic excited
BAND_TOP_OF_RATE = 1.0 / 8.0  # the highest line: this fraction of the rate (Hz)


def _gains(search: Mapping[str, HoldSearch]) -> dict[str, float]:
    return {a: (s.accepted if s.accepted is not None else s.gain) for a, s in search.items()}


def listen(run: Run, plan: Plan, interface: Interface) -> list[Tone]:
    """The tones of the machine held at rest by the ladder's smallest gain."""
    g0 = plan.hold.start_v_per_m
    rec = run(hold_experiment("listen", {a: g0 for a in AXES}, plan.listen_s,
                              interface.rate_hz, plan.box_m, plan.following_error_m))
    return find_tones(rec.measured, rec.rate_hz, TONE_FLOOR_M)


def holding_law(run: Run, plan: Plan, interface: Interface, freqs: list[float]
                ) -> tuple[dict[str, float], dict[str, HoldSearch]]:
    """The P gains (V/m) the step tests accept, and each axis' ladder. A ladder that fails
    raises ValueError (its reason)."""
    rule = plan.hold
    search = {a: HoldSearch(rule) for a in AXES}
    i = 0
    while not all(s.done for s in search.values()):
        rec = run(step_experiment(f"step_{i}", _gains(search), rule.step_m, rule.window_s,
                                  interface.rate_hz, plan.box_m, plan.following_error_m))
        n = rec.n_ticks
        for j, a in enumerate(AXES):
            s = search[a]
            if s.done:
                continue
            _, y = fit_tones(rec.measured[:, j], rec.rate_hz, freqs, smooth_basis(n, 40))
            _, u = fit_tones(rec.effort[:, j], rec.rate_hz, freqs, smooth_basis(n, 40))
            s.judge(step_figures(y, rule.step_m, u))
            if s.failed is not None:
                raise ValueError(f"holding law of axis {a}: {s.failed}")
        i += 1
    return _gains(search), search


@dataclass(frozen=True)
class ProbeResult:
    """One axis' probe: lines (rad/s), the plant's response (m/V, sampled), its
    signal-to-noise per line, the resonances found (rad/s) and the cross responses."""

    w: np.ndarray
    g: np.ndarray
    snr: np.ndarray
    resonances: tuple[float, ...]

    @property
    def reliable(self) -> np.ndarray:
        """The lines measured above the noise (mask)."""
        return self.snr >= RELIABLE_SNR

    @property
    def band_rad_s(self) -> tuple[float, float]:
        ok = self.reliable
        return (float(self.w[ok][0]), float(self.w[ok][-1])) if ok.any() else (
            math.nan, math.nan)


def _resonances(w: np.ndarray, g: np.ndarray, ok: np.ndarray) -> tuple[float, ...]:
    """Reliable lines that stand RESONANCE_RATIO above the geometric mean of the reliable
    lines RESONANCE_NEIGHBOURS away on both sides (a local peak)."""
    idx = np.nonzero(ok)[0]
    mag = np.log(np.abs(g[idx]))
    k = RESONANCE_NEIGHBOURS
    out = []
    for i in range(k, len(idx) - k):
        around = 0.5 * (mag[i - k] + mag[i + k])
        if (mag[i] >= mag[i - k:i + k + 1].max()
                and mag[i] - around >= math.log(RESONANCE_RATIO)):
            out.append(float(w[idx[i]]))
    return tuple(out)


def probe(run: Run, plan: Plan, interface: Interface, gains: Mapping[str, float],
          freqs: list[float]) -> dict[str, ProbeResult]:
    """One short multisine per axis in turn (see the module docstring)."""
    from mill_plant.ident_frf import frf_with_transient

    rate = interface.rate_hz
    p = int(round(plan.probe_period_s * rate))
    w_bin = 2.0 * math.pi * rate / p
    top = 2.0 * math.pi * rate * BAND_TOP_OF_RATE
    out = {}
    for j, a in enumerate(AXES):
        h = [k for k in probe_harmonics(p, rate, w_bin, top, 0.03) if k % 2 == 1
             and all(abs(k * w_bin - f) > 2 * w_bin for f in freqs)]
        w = np.array(h) * w_bin
        shape = np.sqrt(w)
        limit = interface.command_limit_v[j]
        e_rms = min(plan.probe_fraction * plan.box_m * gains[a] / (3.0 * LOOP_PEAK),
                    0.1 * limit / 3.0)
        amp = shape * e_rms / math.sqrt(float(np.sum(shape ** 2)) / 2.0)
        ms = Multisine(rate, p, tuple(h), tuple(float(v) for v in amp),
                       tuple(float(v) for v in schroeder_phases(amp)), 1, 0)
        rec = run(excitation_experiment(f"probe_{a}", gains, {a: ms}, plan.box_m,
                                        plan.following_error_m))
        cols = line_columns(p, p, h)
        _, y = fit_tones(rec.measured[:p, j], rate, freqs, cols)
        _, u = fit_tones(rec.effort[:p, j], rate, freqs, cols)
        g, snr = frf_with_transient(u, y, h)
        res = ProbeResult(w, g, snr, ())
        out[a] = ProbeResult(w, g, snr, _resonances(w, g, res.reliable))
    return out


def _loop_responses(pr: ProbeResult, kp: float, w: np.ndarray,
                    prior: Callable[[np.ndarray], np.ndarray] | None
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(G S, S) of the holding loop at w from the probe's reliable lines (log-log
    interpolation); below them the bound (LOOP_PEAK / kp, LOOP_PEAK) or the prior model's
    response (`prior(w)`: m/V, sampled); above them the last line falling as 1/w^2."""
    ok = pr.reliable
    if not ok.any():
        raise ValueError("the probe measured no line above the noise")
    wr, gr = pr.w[ok], pr.g[ok]
    lw = np.log(w)
    mag = np.interp(lw, np.log(wr), np.log(np.abs(gr)))
    ph = np.interp(lw, np.log(wr), np.unwrap(np.angle(gr)))
    g = np.exp(mag + 1j * ph)
    hi = w > wr[-1]
    g[hi] = gr[-1] * (wr[-1] / w[hi]) ** 2
    t, s = g / (1.0 + kp * g), 1.0 / (1.0 + kp * g)
    lo = w < wr[0]
    if prior is not None:
        gp = prior(w[lo])
        t[lo], s[lo] = gp / (1.0 + kp * gp), 1.0 / (1.0 + kp * gp)
    else:
        t[lo], s[lo] = LOOP_PEAK / kp, LOOP_PEAK
    return t, s


def multisines(plan: Plan, interface: Interface, probes: Mapping[str, ProbeResult],
               gains: Mapping[str, float], freqs: list[float],
               prior: Mapping[str, Callable[[np.ndarray], np.ndarray]] | None = None
               ) -> tuple[dict[str, Multisine], dict[str, Multisine]]:
    """(identification, verification) multisines per axis (see the module docstring)."""
    rate = interface.rate_hz
    p = int(round(plan.ident_period_s * rate))
    w_lo = 2.0 * math.pi / plan.ident_period_s
    w_hi = 2.0 * math.pi * rate * BAND_TOP_OF_RATE
    n = plan.lines_per_axis
    w_bin = 2.0 * math.pi * rate / p
    wanted: dict[str, Sequence[float]] = {}
    dense: dict[str, Sequence[float]] = {}
    for a in AXES:
        wanted[a] = list(np.geomspace(w_lo, w_hi, n))
        near: list[float] = []
        for wr in probes[a].resonances:
            lo, hi = int(math.ceil(wr * (1 - DENSE_BAND) / w_bin)), int(
                math.floor(wr * (1 + DENSE_BAND) / w_bin))
            near += [k * w_bin for k in range(lo, hi + 1)]
        dense[a] = near
    rr = int(3 * n / math.log(w_hi / w_lo))  # below: fewer harmonics than lines wanted
    lines = allocate_lines(wanted, p, rate, freqs, round_robin_to=rr, first=dense)
    ident, verify = {}, {}
    for j, a in enumerate(AXES):
        h = lines[a]
        w = np.array(h) * w_bin
        t, s = _loop_responses(probes[a], gains[a], w, None if prior is None else prior[a])
        working = plan.working_fraction * plan.box_m
        budget = plan.command_fraction * interface.command_limit_v[j]
        amp, ph = shape_lines(rate, p, h, t, s, working, budget)
        vamp, vph = shape_lines(rate, p, h, t, s, working, budget, verification_scale=0.7)
        fade = p // 2
        ident[a] = Multisine(rate, p, h, tuple(float(v) for v in amp),
                             tuple(float(v) for v in ph), plan.ident_repetitions, 1, fade)
        verify[a] = Multisine(rate, p, h, tuple(float(v) for v in vamp),
                              tuple(float(v) for v in vph), plan.verify_repetitions, 1, fade)
    return ident, verify


def clean(rec: Record, freqs: list[float], period_ticks: int,
          harmonics: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """(u, y) of a record without the tones (fitted beside the excited lines near them)."""
    w_bin = 2.0 * math.pi * rec.rate_hz / period_ticks
    near = [h for h in harmonics if any(abs(h * w_bin - f) < 0.2 * f for f in freqs)]
    cols = line_columns(rec.n_ticks, period_ticks, near)
    _, u = fit_tones(rec.effort, rec.rate_hz, freqs, cols)
    _, y = fit_tones(rec.measured, rec.rate_hz, freqs, cols)
    return u, y


@dataclass(frozen=True)
class AxisIdent:
    """One axis: the order search and the identified model (IdentResult)."""

    search: Any  # mill_plant.ident_order.OrderSearch
    result: Any  # mill_plant.identification.IdentResult
    linear: np.ndarray | None = None  # the lines whose response is the same at both
    # amplitudes (mask; `ident_linearity.linear_lines`), the order search's lines
    frequency_model: bool = False  # the result is the frequency-domain fit of those lines
    friction: Any = None  # mill_plant.ident_friction.FrictionFit where the lines disagreed


def _friction(u: tuple[np.ndarray, np.ndarray], raw: tuple[np.ndarray, np.ndarray],
              y: tuple[np.ndarray, np.ndarray], v: tuple[np.ndarray, np.ndarray],
              ms: Multisine, vs: Multisine, stuck_m_s: float) -> Any:
    """An axis' dry friction from its identification and verification records (tone-free
    commands `u`, the commands as applied `raw`, tone-free positions `y`, the plant's
    velocities `v`, each (ident, verify); standing below `stuck_m_s`): the levels whose
    effective inputs make the two amplitudes' FRFs agree (`mill_plant.ident_friction`)."""
    from mill_plant.ident_friction import estimate_friction

    def frf(k: int, sig: Multisine, static_v: float, coulomb_v: float) -> np.ndarray:
        ue = _without_friction(u[k], raw[k], v[k], static_v, coulomb_v, stuck_m_s)
        return np.asarray(_line_frf(ue, y[k], ms, sig, variance=False).g)

    def mismatch(static_v: float, coulomb_v: float) -> float:
        gi, gv = frf(0, ms, static_v, coulomb_v), frf(1, vs, static_v, coulomb_v)
        return float(np.sqrt(np.mean(np.abs(gv / gi - 1.0) ** 2)))

    return estimate_friction(mismatch)


def _line_frf(u: np.ndarray, y: np.ndarray, ms: Multisine, sig: Multisine,
              variance: bool = True) -> Any:
    """The FRF at `ms`'s lines of a record run with `sig`'s repetitions (LineFrf, m/V; with
    `variance`, the lines' variance from the single periods)."""
    from mill_plant.ident_frf import frf_at_lines, periodic_average

    av = periodic_average(u, y, ms.period_ticks, sig.repetitions, sig.transient_periods)
    if not variance:
        return frf_at_lines(av.u_avg, av.y_avg, ms.harmonics)
    return frf_at_lines(av.u_avg, av.y_avg, ms.harmonics, av.u_periods, av.y_periods)


def _without_friction(u: np.ndarray, raw: np.ndarray, v: np.ndarray, static_v: float,
                      coulomb_v: float, stuck_m_s: float) -> np.ndarray:
    """The tone-free command `u` less the friction (V): friction acts on the command as
    applied (`raw`) at the plant's velocity `v` (m/s)."""
    from mill_plant.ident_friction import effective_input

    return u - (raw - effective_input(raw, v, static_v, coulomb_v, stuck_m_s))


def _plant_velocity(y: np.ndarray, u: np.ndarray, raw: np.ndarray, model: Any,
                    rate_hz: float) -> np.ndarray:
    """The plant's velocity (m/s) from its tone-free position `y` (m): the tones' removal
    also took the plant's response to the command's part at their frequencies (`raw - u`,
    the holding law's answer to the disturbance), put back through `model` (num, den)."""
    from mill_plant.ident_friction import backward_velocity
    from mill_plant.ident_zoh import simulate_zoh

    return backward_velocity(y + simulate_zoh(model.num, model.den, raw - u, rate_hz), rate_hz)


def identify_axes(ident_rec: Record, verify_rec: Record, ident: Mapping[str, Multisine],
                  verify: Mapping[str, Multisine], freqs: list[float], plan: Plan,
                  encoder_m: tuple[float, float, float] = (1e-8, 1e-8, 1e-8)
                  ) -> tuple[dict[str, AxisIdent], dict[tuple[str, str], np.ndarray]]:
    """Per axis the order and the model; the 3x3 response at each axis' lines. Where an
    axis' lines respond differently at the two amplitudes, its dry friction is estimated
    and, where it explains the difference, the model is identified from the input that
    reaches the plant (the command less the friction; standing: a velocity below half an
    encoder count (`encoder_m`, m) per tick)."""
    from mill_plant.ident_friction import standing_velocity_m_s
    from mill_plant.ident_linearity import choose_order, linear_lines, refit_if_nonlinear
    from mill_plant.ident_mimo import cross_frf
    from mill_plant.ident_order import order_search
    from mill_plant.identification import Record as IdRecord
    from mill_plant.identification import identify

    first = next(iter(ident.values()))
    p = first.period_ticks
    every = sorted(h for ms in ident.values() for h in ms.harmonics)
    ui, yi = clean(ident_rec, freqs, p, every)
    uv, yv = clean(verify_rec, freqs, p, every)
    lines = {a: ms.harmonics for a, ms in ident.items()}
    frf = cross_frf(ui, yi, p, first.repetitions, first.transient_periods, lines)
    out = {}
    for j, a in enumerate(AXES):
        ms, vs = ident[a], verify[a]
        val = _line_frf(uv[:, j], yv[:, j], ms, vs)
        idf = _line_frf(ui[:, j], yi[:, j], ms, ms)
        # the lines whose response does not depend on the amplitude (friction's does)
        lin = linear_lines(frf[(a, a)], val.g, idf.g_var, val.g_var)
        w = np.asarray(ms.frequencies_rad_s)
        search = order_search(w[lin], frf[(a, a)][lin], val.g[lin], 1.0 / ms.rate_hz,
                              plan.max_poles, plan.order_tolerance)
        fric = None
        if not lin.all():
            stuck = standing_velocity_m_s(encoder_m[j], ms.rate_hz)
            raw = (ident_rec.effort[:, j], verify_rec.effort[:, j])
            vel = (_plant_velocity(yi[:, j], ui[:, j], raw[0], search.chosen, ms.rate_hz),
                   _plant_velocity(yv[:, j], uv[:, j], raw[1], search.chosen, ms.rate_hz))
            fric = _friction((ui[:, j], uv[:, j]), raw, (yi[:, j], yv[:, j]), vel, ms, vs,
                             stuck)
            if fric.kept:
                log(f"commission: {a}: dry friction {fric.coulomb_v * 1e3:.1f} mV sliding, "
                    f"{fric.static_v * 1e3:.1f} mV standing: the lines' disagreement "
                    f"{fric.mismatch_without:.3f} -> {fric.mismatch:.3f} with it taken out")
                ui, uv = ui.copy(), uv.copy()
                ui[:, j] = _without_friction(ui[:, j], raw[0], vel[0], fric.static_v,
                                             fric.coulomb_v, stuck)
                uv[:, j] = _without_friction(uv[:, j], raw[1], vel[1], fric.static_v,
                                             fric.coulomb_v, stuck)
                frf.update(cross_frf(ui, yi, p, first.repetitions, first.transient_periods,
                                     lines))
                val = _line_frf(uv[:, j], yv[:, j], ms, vs)
                idf = _line_frf(ui[:, j], yi[:, j], ms, ms)
                lin = linear_lines(frf[(a, a)], val.g, idf.g_var, val.g_var)
                search = order_search(w[lin], frf[(a, a)][lin], val.g[lin], 1.0 / ms.rate_hz,
                                      plan.max_poles, plan.order_tolerance)
        if not lin.all():
            log(f"commission: {a}: {int((~lin).sum())} of {len(lin)} lines respond differently "
                "at the verification's amplitude (left out of the order search)")
        c = search.chosen if lin.all() else choose_order(search, w[lin], val.g[lin],
                                                         1.0 / ms.rate_hz)
        vrec = IdRecord(uv[:, j], yv[:, j], p, vs.repetitions, vs.transient_periods,
                        ms.harmonics)
        # the record starts where the return and settle left the axis, not at rest: the
        # initial state is estimated (a slow mode's free response would bias the poles)
        res = identify(ui[:, j], yi[:, j], ms.rate_hz, p, ms.repetitions,
                       ms.transient_periods, ms.harmonics, c.n_poles, c.n_zeros, verify=vrec,
                       initial_state="free", stable_start=True)
        res, refit = refit_if_nonlinear(res, lin, val.g, ui[:, j], yi[:, j], uv[:, j],
                                        yv[:, j], p, ms.repetitions, vs.repetitions,
                                        ms.transient_periods)
        if refit:
            log(f"commission: {a}: the frequency-domain fit of the linear lines replaces the "
                "output-error model (which fits them worse)")
        out[a] = AxisIdent(search, res, lin, refit, fric)
    return out, frf


@dataclass(frozen=True)
class Disturbance:
    """The tones (frequency rad/s, amplitude m and phase per axis at the hold's first tick)
    and the noise left (RMS m per axis) of the quiet hold, the identified loop's part taken
    out."""

    tones: list[Tone]
    noise_m: tuple[float, float, float]
    residual: np.ndarray  # (n, 3) m: the disturbance as measured (tones included)
    started_s: float = 0.0  # the machine's time at the hold's first tick (s)

    def tones_at(self, t_s: float) -> list[Tone]:
        """The tones with their phases at machine time `t_s` (s)."""
        return [t.advanced(t.frequency_rad_s * (t_s - self.started_s)) for t in self.tones]


NOISE_SETTLE_S = 1.0  # the quiet hold's start left out of the noise (s): the hold settles
NOISE_LOW_RAD_S = 30.0  # the noise is the residual above this (below: drift, friction)


def disturbance(quiet: Record, models: Mapping[str, tuple[np.ndarray, np.ndarray]],
                freqs: list[float]) -> Disturbance:
    """The measured disturbance: encoder reading minus the identified model's response to
    the applied command (`models`: axis -> num, den in m/V), and minus the model's free
    response from the hold's initial state and a quadratic trend (least squares over the
    modes' responses and 1, t, t^2: a machine that keeps its state starts the hold where
    the last experiment left it, and the model is not determined below its lowest line)."""
    from mill_plant.ident_zoh import free_response_basis, simulate_zoh

    d = np.empty_like(quiet.measured)
    for j, a in enumerate(AXES):
        num, den = models[a]
        d[:, j] = quiet.measured[:, j] - simulate_zoh(num, den, quiet.effort[:, j],
                                                      quiet.rate_hz)
        t = np.linspace(-1.0, 1.0, len(d))
        free = np.column_stack([free_response_basis(den, len(d), quiet.rate_hz),
                                np.ones_like(t), t, t * t])
        ts = np.arange(len(d)) / quiet.rate_hz  # the tones heard, fitted with it
        heard = [f(w * ts) for w in freqs for f in (np.cos, np.sin)]
        coef = np.linalg.lstsq(np.column_stack([free, *heard]), d[:, j], rcond=None)[0]
        d[:, j] -= free @ coef[:free.shape[1]]
    found = find_tones(d, quiet.rate_hz, TONE_FLOOR_M)
    known = [t.frequency_rad_s for t in found]
    for f in freqs:  # a tone the listening found but the quiet hold hides below its floor
        if all(abs(f - k) > 1e-3 * f for k in known):
            known.append(f)
    tones, rest = fit_tones(d, quiet.rate_hz, known)
    tones = [t for t in tones if max(t.amplitude_m) >= TONE_FLOOR_M]
    settled = rest[min(len(rest) // 2, int(NOISE_SETTLE_S * quiet.rate_hz)):]
    spec = np.fft.rfft(settled - settled.mean(axis=0), axis=0)
    w = 2 * math.pi * np.fft.rfftfreq(len(settled), 1.0 / quiet.rate_hz)
    spec[w < NOISE_LOW_RAD_S] = 0.0  # slower than the loops' band: drift, not noise
    noise = tuple(float(v) for v in np.sqrt(np.mean(
        np.fft.irfft(spec, len(settled), axis=0) ** 2, axis=0)))
    return Disturbance(sorted(tones, key=lambda t: -max(t.amplitude_m)), noise,  # type: ignore[arg-type]
                       d, quiet.started_s)
