"""Tests for mill_control.hinf: controller files, the published controllers, LtiAxisController."""

import math
import time

import numpy as np
import pytest
import scipy.signal

from mill_common.config import ConfigError
from mill_control.hinf import LtiAxisController, load_controller_file, shipped_controller_path

DT = 1e-3

# the published data, V/um (facts note)
PUBLISHED = {
    "x": ([-1.6e4, -0.2173, -0.009474], [-5.693e7, -5.266e4, -1.6, -0.0244], 5.2563e5),
    "y": ([-1.8e5, -0.008028, *np.roots([1, 1.636, 8.185])],
          [-1.773e5, -3.09e4, -420.1, -0.15, -0.02494], 2881.1),
    "z": ([-1.2e4, -606.9, *np.roots([1, 0.5597, 4.354])],
          [-3.892e4, -15.38, -1.2, *np.roots([1, 2.957e4, 3.585e8])], 3.8912e5),
}


@pytest.fixture(scope="module")
def published():
    return load_controller_file(shipped_controller_path("published_hinf"))


def _dense_freq(a, b, c, d, z):
    n = a.shape[0]
    return np.array([(c @ np.linalg.solve(zi * np.eye(n) - a, b))[0, 0] + d[0, 0] for zi in z])


def test_published_matches_zpk(published):
    w = np.array([1e-3, 0.01, 1.0, 75.0, 160.0, 1e3, 1e4, 1e6])
    for ax, (z, p, k) in PUBLISHED.items():
        ctrl = published[ax]
        _, ref = scipy.signal.freqs_zpk(z, p, k, w)
        got = ctrl.freqresp(w) / 1e6  # V/m -> V/um
        np.testing.assert_allclose(got, ref, rtol=1e-9)
        dc = k * np.prod(-np.asarray(z)) / np.prod(-np.asarray(p))
        assert ctrl.dcgain() / 1e6 == pytest.approx(float(np.real(dc)), rel=1e-9)
    assert published["z"].dcgain() / 1e6 == pytest.approx(0.0479149, rel=1e-5)


@pytest.mark.parametrize("method,scipy_method", [("tustin", "bilinear"), ("zoh", "zoh")])
def test_discretisation_matches_scipy(published, method, scipy_method):
    w = np.geomspace(1e-3, 0.95 * math.pi / DT, 300)
    for ax in "xyz":
        ctrl = published[ax]
        disc = LtiAxisController(ctrl, 1 / DT, method).discrete
        a, b, c, d, _ = scipy.signal.cont2discrete(ctrl.to_ss(), DT, method=scipy_method)
        ref = _dense_freq(a, b, c, d, np.exp(1j * w * DT))
        np.testing.assert_allclose(disc.freqresp(w), ref, rtol=1e-6)


def test_tustin_maps_kx_fast_pole_near_minus_one(published):
    poles = LtiAxisController(published["x"], 1000.0).discrete.poles()
    fast = poles[np.argmin(poles.real)]
    assert fast.real == pytest.approx(-0.99993, abs=1e-5)
    assert fast.real == pytest.approx((1 - 5.693e7 * DT / 2) / (1 + 5.693e7 * DT / 2), rel=1e-9)
    zoh = LtiAxisController(published["x"], 1000.0, "zoh").discrete.poles()
    assert np.min(np.abs(zoh)) < 1e-20  # ZOH sends it to ~0


def test_reduction_keeps_dc_gain_and_lowers_order(published):
    orders = {}
    for ax in "xyz":
        ctrl = published[ax]
        red = LtiAxisController(ctrl, 1000.0, reduce_above_rad_s=1e4)
        orders[ax] = red.order
        assert ctrl.residualize_above(1e4).dcgain() == pytest.approx(ctrl.dcgain(), rel=1e-12)
        # Tustin keeps z = 1 <-> s = 0; rounding is amplified by the slow poles (~1/(1-z))
        assert red.discrete.dcgain() == pytest.approx(ctrl.dcgain(), rel=1e-9)
        assert np.all(np.abs(red.discrete.poles()) < 0.999999)
        assert np.all(np.real(red.discrete.poles()) > 0)  # no stiff modes near z = -1 left
    assert orders == {"x": 2, "y": 3, "z": 2}


def test_clamp_and_saturated_flag(published):
    c = LtiAxisController(published["z"], 1000.0, limit_v=10.0)
    u, sat = c.step(1e-6)  # 1 um: Kz's feedthrough ~0.82 V/um after Tustin
    assert not sat and abs(u) < 10.0
    c.reset()
    u, sat = c.step(1e-3)
    assert sat and u == 10.0
    c.reset()
    u, sat = c.step(-1e-3)
    assert sat and u == -10.0
    c.reset()
    u, sat = c.step(0.0, feedforward_v=12.0)
    assert sat and u == 10.0
    u, sat = c.step(0.0, feedforward_v=3.5)
    assert not sat and u == pytest.approx(3.5)
    with pytest.raises(ValueError, match="NaN"):
        c.step(float("nan"))


def test_anti_windup_shortens_recovery(published):
    """Z, 1 mm error for 0.5 s then 0: ticks spent saturated after the error is removed."""
    counts = {}
    for aw in (False, True):
        c = LtiAxisController(published["z"], 1000.0, limit_v=10.0, anti_windup=aw)
        out = [c.step(1e-3 if k < 500 else 0.0) for k in range(1500)]
        counts[aw] = sum(1 for u, s in out[500:] if s)
        assert all(abs(u) <= 10.0 for u, _ in out)
    assert counts[False] >= 700  # measured 775 ticks
    assert counts[True] <= 300  # measured 257 ticks


def test_anti_windup_realisable_error(published):
    """While clamped the state moves as if the error were the realisable one."""
    c = LtiAxisController(published["z"], 1000.0, limit_v=10.0, anti_windup=True)
    ref = published["z"].discretize(DT, "tustin").stepper()
    for e in (5e-4, 8e-4, 2e-4, 0.0):
        u, sat = c.step(e)
        assert sat
        d = c.discrete.d
        e_r = e + (u - ref.output(e)) / d
        assert ref.output(e_r) == pytest.approx(u, rel=1e-9)
        ref.update(e_r)
    assert c._stepper.state() == pytest.approx(ref.state(), rel=1e-12)


def test_steps_equal_dlsim(published):
    rng = np.random.default_rng(1)
    e = rng.normal(0.0, 1e-6, 400)
    for ax in "xyz":
        c = LtiAxisController(published[ax], 1000.0, limit_v=1e12)
        got = np.array([c.step(float(v))[0] for v in e])
        a, b, cc, d = c.discrete.to_ss()
        _, ref, _ = scipy.signal.dlsim((a, b, cc, d, DT), e)
        scale = np.max(np.abs(ref))
        assert np.max(np.abs(got - ref[:, 0])) <= 1e-12 * scale
        c.reset()
        assert c.step(float(e[0]))[0] == got[0]  # deterministic after reset


def test_step_is_fast(published):
    c = LtiAxisController(published["y"], 1000.0)
    n = 20000
    t0 = time.perf_counter()
    for k in range(n):
        c.step(1e-7 * (k % 5))
    per_call = (time.perf_counter() - t0) / n
    assert per_call < 20e-6  # about 2 us measured; loose bound for slow CI


def _write(tmp_path, text):
    p = tmp_path / "k.yaml"
    p.write_text(text)
    return p


GOOD = """input_unit: mm
output_unit: V
axes:
  x: {form: tf, num: [2.0, 1.0], den: [1.0, 10.0]}
  y: {form: ss, a: [[-1.0, 0.0], [0.0, -2.0]], b: [1.0, 1.0], c: [1.0, 3.0], d: 0.5}
  z: {form: zpk, zeros: [[-1.0, 2.0]], poles: [-3.0, -4.0], gain: 2.0}
"""


def test_file_forms_and_units(tmp_path):
    ks = load_controller_file(_write(tmp_path, GOOD))
    assert ks["x"].dcgain() == pytest.approx(0.1 * 1e3)
    assert ks["y"].dcgain() == pytest.approx((1.0 + 1.5 + 0.5) * 1e3)
    assert ks["z"].dcgain() == pytest.approx(2.0 * 5.0 / 12.0 * 1e3)
    assert not any(k.is_discrete for k in ks.values())


@pytest.mark.parametrize("text,match", [
    (GOOD.replace("output_unit: V", "output_unit: V\nunits: um"), r"units: unknown key"),
    (GOOD.replace("gain: 2.0", "gian: 2.0"), r"axes\.z\.gian: unknown key"),
    (GOOD.replace("form: zpk", "form: zkp"), r"axes\.z\.form: 'zkp' is not one of"),
    (GOOD.replace("num: [2.0, 1.0]", "num: [1.0, 2.0, 1.0]"), r"axes\.x: improper"),
    (GOOD.replace("zeros: [[-1.0, 2.0]]", "zeros: [[-1.0, 2.0], -5]"), r"axes\.z: improper"),
    (GOOD.replace("d: 0.5", "d: .inf"), r"axes\.y\.d: must be finite"),
    (GOOD.replace("den: [1.0, 10.0]", "den: [1.0, .nan]"), r"axes\.x\.den\[1\]: must be"),
    (GOOD.replace("[[-1.0, 2.0]]", "[[-1.0, 0.0]]"), r"axes\.z\.zeros\[0\]: imaginary"),
    (GOOD.replace("input_unit: mm", "input_unit: nm"), r"input_unit: 'nm' is not one of"),
    (GOOD.replace("  x:", "  w:"), r"axes\.w: unknown key"),
    (GOOD.replace("b: [1.0, 1.0]", "b: [1.0]"), r"axes\.y\.b: expected 2 numbers"),
])
def test_file_errors(tmp_path, text, match):
    with pytest.raises(ConfigError, match=match):
        load_controller_file(_write(tmp_path, text))


def test_unknown_shipped_name():
    with pytest.raises(ConfigError,
                       match="unknown controller file .no_such_controllers. \\(shipped: published"):
        shipped_controller_path("no_such_controllers")
    assert shipped_controller_path("published_hinf.yaml").name == "published_hinf.yaml"


def _notch(zeta_zero: float) -> LtiAxisController:
    """A biproper notch at 300 rad/s (zeros of damping `zeta_zero`, poles 0.7), 1 V/um."""
    from mill_common.lti import modal_from_tf

    w = 300.0
    k = modal_from_tf([1e6, 2e6 * zeta_zero * w, 1e6 * w * w], [1.0, 2 * 0.7 * w, w * w])
    return LtiAxisController(k, 1000.0, "tustin", limit_v=1.0, anti_windup=True)


def test_conditioning_is_used_only_where_it_leaves_the_controller_damped(published):
    from mill_control.hinf import conditioning_is_damped

    assert not conditioning_is_damped(_notch(0.03).discrete)  # the notch's zeros ring
    assert conditioning_is_damped(_notch(0.5).discrete)
    # the published controllers keep their conditioning (the bilinear zero at -1 aside)
    assert all(conditioning_is_damped(LtiAxisController(published[a], 1000.0).discrete)
               for a in "xyz")


def test_a_lightly_damped_controller_moves_with_the_error_while_clamped():
    """Clamped, the notched controller's state moves as without anti-windup; the damped
    one's is conditioned (another command after the clamp)."""
    err = np.concatenate([np.full(20, 5e-6), np.zeros(30)])  # 5 V asked of a 1 V clamp
    for zeta, same in ((0.03, True), (0.5, False)):
        a, b = _notch(zeta), _notch(zeta)
        b.anti_windup = False
        ua = [a.step(e)[0] for e in err]
        ub = [b.step(e)[0] for e in err]
        assert np.allclose(ua, ub, atol=1e-12) is same
