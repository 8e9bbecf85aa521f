"""Tests for the axis identification (mill_plant.identification).

Synthetic experiments as the thesis ran them: a multisine added to the output of a low-gain
P controller around the thesis plants (exact ZOH, stepped tick by tick), the recorded plant
input and encoder output identified back. X and Y run at 200 Hz to keep the tests fast (their
dynamics are below 5 Hz), Z at 1 kHz (its -607 rad/s pole needs lines up to 200 Hz), and X
once at 1 kHz with five repetitions, as the shipped experiments run.
"""

import numpy as np
import pytest

from mill_common.excitation import Multisine, design_multisine, verification_of
from mill_common.lti import modal_from_tf
from mill_plant.identification import (
    Record,
    fit_percent,
    fit_tf_frequency,
    frf_at_lines,
    identify,
    periodic_average,
    refine_time_domain,
    simulate_zoh,
)
from mill_plant.sim import quantize

UM = 1e-6
# axis: num (m/V), den, n_poles, n_zeros, kp (V/m), rate (Hz), f_min, f_max (Hz), lines,
# transient periods
AXES = {
    "x": ([5.693e4 * UM, 1389 * UM], [1, 0.2268, 0.002058], 2, 1, 100.0, 200, 0.05, 5, 20, 1),
    "y": ([5.48e5 * UM, 1.367e4 * UM], [1, 1.644, 8.198, 0.06571], 3, 1, 50.0, 200, 0.05, 5,
          20, 1),
    # Z's resonant closed-loop mode (time constant about 3 s) needs two 10 s transient periods
    "z": ([3.556e5 * UM, 5.468e6 * UM], [1, 607.5, 344, 2643], 3, 1, 100.0, 1000, 0.1, 200,
          25, 2),
}
RES = 10e-9


def closed_loop(num, den, kp: float, e: np.ndarray, rate_hz: float, resolution_m: float = 0.0,
                noise_m: float = 0.0, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Run the P loop u_k = e_k - kp q(y_k + n_k) from rest; returns (u in V, encoder in m)."""
    st = modal_from_tf(num, den).discretize(1.0 / rate_hz, "zoh").stepper()
    n = len(e)
    noise = np.random.default_rng(seed).normal(0.0, noise_m, n) if noise_m else np.zeros(n)
    u = np.empty(n)
    y = np.empty(n)
    out, upd = st.output, st.update
    for k in range(n):
        m = quantize(out(0.0) + noise[k], resolution_m)
        uk = e[k] - kp * m
        upd(uk)
        u[k] = uk
        y[k] = m
    return u, y


def experiment(axis: str, repetitions: int = 3, rate_hz: float | None = None,
               noise_m: float = 0.0, resolution_m: float = 0.0):
    num, den, npo, nze, kp, rate, fmin, fmax, nl, tr = AXES[axis]
    rate = rate_hz or rate
    ms = design_multisine(rate, fmin, fmax, nl, repetitions=repetitions, transient_periods=tr,
                          position_amplitude_m=20e-6, plant=modal_from_tf(num, den),
                          kp_v_per_m=kp)
    vs = verification_of(ms)
    u, y = closed_loop(num, den, kp, ms.table(), rate, resolution_m, noise_m, seed=1)
    uv, yv = closed_loop(num, den, kp, vs.table(), rate, resolution_m, noise_m, seed=2)
    res = identify(u, y, rate, ms.period_ticks, ms.repetitions, ms.transient_periods,
                   ms.harmonics, npo, nze, verify=Record.from_multisine(vs, uv, yv))
    return ms, res, (u, y)


def _match(est: np.ndarray, true: np.ndarray) -> np.ndarray:
    return np.array([true[np.argmin(np.abs(true - p))] for p in est])


@pytest.fixture(scope="module", params=["x", "y", "z"])
def noise_free(request):
    return request.param, *experiment(request.param)


@pytest.fixture(scope="module", params=["x", "y", "z"])
def noisy(request):
    noise = {"x": 1e-6, "y": 1e-6, "z": 0.1e-6}[request.param]
    return request.param, noise, *experiment(request.param, noise_m=noise, resolution_m=RES)


# -- whole procedure ----------------------------------------------------------------------

def test_noise_free_recovers_the_plant(noise_free):
    axis, ms, r, _ = noise_free
    num, den, npo, nze = AXES[axis][:4]
    tp, tz = np.roots(den), np.roots(num)
    assert len(r.poles) == npo and len(r.zeros) == nze
    for est, true, sig in ((r.poles, tp, r.pole_uncertainty), (r.zeros, tz, r.zero_uncertainty)):
        ref = _match(est, true)
        err = np.abs(est - ref)
        for p, q, e, s in zip(est, ref, err, sig):
            if r.in_band(q):
                assert e <= 0.01 * abs(q), (axis, p, q)
            else:  # below the band: reported with an uncertainty that covers the error
                assert np.isfinite(s) and e <= 3 * abs(s) + 1e-6 * abs(q), (axis, p, q, s)
    assert r.fit_id_percent > 99.9 and r.fit_val_percent >= 99.0
    assert r.fit_id_freq_percent > 99.0 and r.fit_val_freq_percent > 99.0
    # the thesis's coefficients (um/V) come back
    assert r.num_um == pytest.approx(np.array(num) / UM, rel=1e-3)
    assert r.den == pytest.approx(den, rel=1e-3)
    # band and plot data
    assert r.band_rad_s == pytest.approx((ms.frequencies_rad_s[0], ms.frequencies_rad_s[-1]))
    assert r.w.shape == r.g_meas.shape == r.g_model.shape == (len(ms.harmonics),)
    assert r.t.shape == r.y_id_meas.shape == r.y_id_sim.shape == r.y_val_sim.shape
    # the designed position amplitudes were reached (the shaping predicted them)
    amp = np.abs(np.fft.rfft(r.y_id_meas)[list(ms.harmonics)]) * 2 / ms.period_ticks
    # (predicted with the sampled plant: the continuous one is 8 % off at 200 Hz, 1 kHz)
    g = modal_from_tf(num, den).discretize(1 / r.rate_hz, "zoh").freqresp(ms.frequencies_rad_s)
    pred = np.abs(g / (1 + AXES[axis][4] * g)) * np.array(ms.amplitudes_v)
    assert amp == pytest.approx(pred, rel=0.02)


def test_band_helper():
    _, r, _ = experiment("x", repetitions=2)
    lo, hi = r.band_rad_s
    assert lo == pytest.approx(2 * np.pi * 0.05) and hi == pytest.approx(2 * np.pi * 5)
    assert r.in_band(-0.2173) and not r.in_band(-0.0095) and not r.in_band(-0.0244)
    assert not r.in_band(-3 * hi * 1.01)


def test_x_at_1khz_five_repetitions():
    ms, r, _ = experiment("x", repetitions=5, rate_hz=1000)
    assert ms.n_ticks == 120_000
    tp = np.array([-0.21733, -0.0094694])
    assert np.abs(r.poles[np.argmax(np.abs(r.poles))] - tp[0]) < 1e-3 * abs(tp[0])
    assert r.fit_val_percent > 99.9 and r.fit_val_freq_percent > 99.0


def test_noise_limits_the_fits(noisy):
    """10 nm encoder + white noise: the time-domain fits sit where the noise puts them."""
    axis, noise, ms, r, _ = noisy
    num, den = AXES[axis][:2]
    sig = np.sqrt(noise ** 2 + RES ** 2 / 12) / np.sqrt(ms.repetitions)  # averaged noise
    for fit, ymeas in ((r.fit_id_percent, r.y_id_meas), (r.fit_val_percent, r.y_val_meas)):
        ratio = sig / np.std(ymeas)
        assert 100 * (1 - 1.25 * ratio) <= fit <= 100 * (1 - 0.75 * ratio), (axis, fit, ratio)
    # frequency fits: bounded by the line-wise standard errors (and a little leakage)
    allowed = np.sqrt(np.sum(r.g_var)) / np.linalg.norm(r.g_meas - r.g_meas.mean())
    assert r.fit_id_freq_percent >= 100 * (1 - 2 * allowed) - 0.5
    # parameters: in-band ones close, all within their reported uncertainty
    for est, true, s in ((r.poles, np.roots(den), r.pole_uncertainty),
                         (r.zeros, np.roots(num), r.zero_uncertainty)):
        ref = _match(est, true)
        for p, q, sp in zip(est, ref, s):
            assert abs(p - q) <= 4 * abs(sp), (axis, p, q, sp)
            if r.in_band(q):
                assert abs(p - q) <= 0.03 * abs(q), (axis, p, q)


def test_realistic_encoder_noise_keeps_one_percent():
    """10 nm quantisation + 30 nm white noise on X: in-band pole within 1 %, fits > 99.5 %."""
    ms = design_multisine(200, 0.05, 5, 20, repetitions=2, position_amplitude_m=20e-6,
                          plant=modal_from_tf(*AXES["x"][:2]), kp_v_per_m=100)
    u, y = closed_loop(*AXES["x"][:2], 100.0, ms.table(), 200, RES, 30e-9, seed=5)
    r = identify(u, y, 200, ms.period_ticks, 2, 1, ms.harmonics, 2, 1)
    fast = r.poles[np.argmax(np.abs(r.poles))]
    assert abs(fast + 0.21733) < 0.01 * 0.21733
    assert r.fit_id_percent > 99.5 and r.fit_id_freq_percent > 99.5
    assert r.fit_val_percent is None


# -- the pieces ---------------------------------------------------------------------------

def test_periodic_average_and_exact_frf_bins():
    ms = design_multisine(100, 1, 20, 8, period_s=2.0, repetitions=4, amplitudes_v=1.0)
    u = ms.table()
    y = np.zeros_like(u)
    y[1:] += 0.5 * u[:-1]
    y[2:] += 0.2 * u[:-2]  # FIR: y_k = 0.5 u_{k-1} + 0.2 u_{k-2}
    avg = periodic_average(u, y, ms.period_ticks, 4, 1)
    assert avg.u_avg == pytest.approx(u[:ms.period_ticks], abs=1e-12)
    assert avg.u_se.max() < 1e-12 and avg.y_periods.shape == (4, ms.period_ticks)
    frf = frf_at_lines(avg.u_avg, avg.y_avg, ms.harmonics, avg.u_periods, avg.y_periods)
    z = np.exp(1j * ms.frequencies_rad_s / 100)
    assert frf.g == pytest.approx(0.5 / z + 0.2 / z ** 2, rel=1e-10)
    assert np.all(frf.g_var < 1e-20)
    assert np.abs(frf.u_lines) == pytest.approx(np.ones(8), rel=1e-10)
    # repetitions None: every whole period after the transient
    assert len(periodic_average(u, y, ms.period_ticks, None, 1).y_periods) == 4


def test_too_few_periods():
    u = np.zeros(28000)
    with pytest.raises(ValueError, match=r"^too few periods: got 1\.4 periods of 20000 ticks, "
                                         r"need at least 3$"):
        periodic_average(u, u, 20000, 2, 1)
    with pytest.raises(ValueError, match="lengths differ"):
        periodic_average(u, u[:-1], 20000, 2, 1)


def test_order_too_high():
    w = np.array([1.0, 2.0])
    g = 1 / (1j * w + 1)
    with pytest.raises(ValueError, match=r"^order too high: 2 poles \+ 1 zero need 4 "
                                         r"parameters, the data has 2 excited lines$"):
        fit_tf_frequency(w, g, 2, 1)
    with pytest.raises(ValueError, match="improper"):
        fit_tf_frequency(np.arange(1.0, 10), np.ones(9, complex), 1, 2)
    ms = design_multisine(100, 1, 2, 2, period_s=1.0, repetitions=2, amplitudes_v=1.0)
    u = ms.table()
    with pytest.raises(ValueError, match="order too high: 3 poles"):
        identify(u, u, 100, ms.period_ticks, 2, 1, ms.harmonics, 3, 1)


def test_fit_percent():
    x = np.array([1.0, 2.0, 4.0, 3.0])
    assert fit_percent(x, x) == 100.0
    assert fit_percent(x, np.full(4, x.mean())) == pytest.approx(0.0)
    d = np.array([0.1, -0.1, 0.1, -0.1])
    assert fit_percent(x, x + d) == pytest.approx(100 * (1 - 0.2 / np.linalg.norm(x - 2.5)))
    gz = np.array([1 + 1j, 2 - 1j, -1j])
    assert fit_percent(gz, gz) == 100.0
    assert fit_percent(gz, gz * 1.01) == pytest.approx(
        100 * (1 - 0.01 * np.linalg.norm(gz) / np.linalg.norm(gz - gz.mean())))
    with pytest.raises(ValueError, match="constant"):
        fit_percent(np.ones(3), np.zeros(3))


def test_frequency_fit_exact_on_model_data():
    num, den = AXES["z"][:2]
    w = np.geomspace(0.6, 1200, 25)
    n, d = fit_tf_frequency(w, modal_from_tf(num, den).freqresp(w), 3, 1)
    assert d[0] == 1.0
    assert np.sort_complex(np.roots(d)) == pytest.approx(np.sort_complex(np.roots(den)),
                                                          rel=1e-7)
    assert n == pytest.approx(num, rel=1e-7)


def test_simulate_zoh_matches_the_plant_stepper():
    rng = np.random.default_rng(0)
    u = rng.normal(0, 1, 3000)
    for num, den in (AXES["x"][:2], AXES["y"][:2], AXES["z"][:2]):
        st = modal_from_tf(num, den).discretize(1e-3, "zoh").stepper()
        ref = np.array([st.step(v) for v in u])
        assert simulate_zoh(num, den, u, 1000) == pytest.approx(ref, rel=1e-9,
                                                                abs=1e-12 * np.abs(ref).max())


def test_time_refinement_from_a_poor_start_and_free_initial_state():
    num, den = AXES["y"][:2]
    ms = design_multisine(200, 0.05, 5, 20, repetitions=2, position_amplitude_m=20e-6,
                          plant=modal_from_tf(num, den), kp_v_per_m=50)
    u, y = closed_loop(num, den, 50.0, ms.table(), 200)
    y = y + 3e-4  # encoder zero somewhere else
    bad_den = np.real(np.poly([-0.6 + 3.2j, -0.6 - 3.2j, -0.05]))
    for init in ("rest", "free"):
        tf = refine_time_domain([0.5, 0.05], bad_den, u, y, 200, initial_state=init)
        assert np.sort_complex(tf.poles) == pytest.approx(np.sort_complex(np.roots(den)),
                                                          rel=1e-6)
        assert tf.zeros == pytest.approx(np.roots(num), rel=1e-6)
        assert tf.offset_m == pytest.approx(3e-4, rel=1e-6)
    with pytest.raises(ValueError, match="initial_state"):
        refine_time_domain(num, den, u, y, 200, initial_state="steady")


@pytest.mark.parametrize("poles", [
    [-0.2173, -0.0095],
    [-0.5, -3.0, -20.0],
    [-0.8 + 2.7j, -0.8 - 2.7j, -0.008],
    [-1 + 1j, -1 - 1j, -0.3, -40.0, -2.0],
    [-600.0, -0.28 + 2.07j, -0.28 - 2.07j],
])
def test_stable_denominator_parametrisation_round_trip(poles):
    from mill_plant.ident_output_error import StableDenominator

    par = StableDenominator(len(poles))
    back = par.poles(par.from_poles(np.array(poles, complex), 1e-6))
    assert np.sort_complex(back) == pytest.approx(np.sort_complex(np.array(poles)), rel=1e-12)
    # any parameters give a stable denominator
    rng = np.random.default_rng(1)
    for _ in range(20):
        assert np.all(par.poles(rng.normal(0, 3, len(poles))).real < 0)


def test_repeated_runs_as_segments():
    """Two runs of one experiment, each from rest with its own encoder zero: segments."""
    num, den = AXES["x"][:2]
    ms = design_multisine(200, 0.05, 5, 20, repetitions=2, position_amplitude_m=20e-6,
                          plant=modal_from_tf(num, den), kp_v_per_m=100)
    runs = [closed_loop(num, den, 100.0, ms.table(), 200) for _ in range(2)]
    us = [r[0] for r in runs]
    ys = [runs[0][1], runs[1][1] + 5e-5]
    r = identify(us, ys, 200, ms.period_ticks, None, 1, ms.harmonics, 2, 1,
                 verify=Record.from_multisine(ms, us, ys))
    assert np.sort(r.poles.real) == pytest.approx(np.sort(np.roots(den)), rel=1e-8)
    assert r.extra["offsets_m"] == pytest.approx((0.0, 5e-5), abs=1e-12)
    assert r.fit_id_percent > 99.99 and r.fit_val_percent > 99.99


def test_multisine_record_round_trip():
    ms = Multisine(100.0, 50, (1, 3), (1.0, 0.5), (0.0, 1.0), repetitions=2)
    rec = Record.from_multisine(ms, np.zeros(150), np.ones(150))
    assert rec.period_ticks == 50 and rec.harmonics == (1, 3) and rec.transient_periods == 1


def test_a_record_that_does_not_start_at_rest_needs_the_free_initial_state():
    """X under its P loop, the record cut 20 s after a 0.05 V step (its slow mode, 0.0095
    rad/s, far from settled): from rest the poles are biased, with the initial modal state
    estimated they are not."""
    num, den, npo, nze, kp, rate, fmin, fmax, nl, tr = AXES["x"]
    ms = design_multisine(rate, fmin, fmax, nl, repetitions=2, transient_periods=tr,
                          position_amplitude_m=20e-6, plant=modal_from_tf(num, den),
                          kp_v_per_m=kp)
    pre = int(20 * rate)
    u, y = closed_loop(num, den, kp, np.concatenate([np.full(pre, 0.05), ms.table()]), rate)
    u, y = u[pre:], y[pre:]
    true = np.roots(den)
    errs = {}
    for init in ("rest", "free"):
        res = identify(u, y, rate, ms.period_ticks, ms.repetitions, ms.transient_periods,
                       ms.harmonics, npo, nze, initial_state=init)
        errs[init] = np.max(np.abs(_match(res.poles, true) - res.poles) / np.abs(true))
    assert errs["free"] < 1e-6
    assert errs["rest"] > 0.1
