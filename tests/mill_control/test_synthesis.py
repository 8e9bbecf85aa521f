"""Tests for mill_control.synthesis: re-synthesis of the published controllers."""

from pathlib import Path

import numpy as np
import pytest
import scipy.signal

from mill_control import synthesis
from mill_control.hinf import load_controller_file
from mill_control.synthesis import (
    SynthesisError,
    Weights,
    synthesize,
    write_controller_file,
)

# plants in um/V (facts note)
GX = ([5.693e4, 1389], [1, 0.2268, 0.002058])
GY = ([5.48e5, 1.367e4], [1, 1.644, 8.198, 0.06571])
GZ = ([3.556e5, 5.468e6], [1, 607.5, 344, 2643])

KX = ([-1.6e4, -0.2173, -0.009474], [-5.693e7, -5.266e4, -1.6, -0.0244], 5.2563e5)
KY = ([-1.8e5, -0.008028, *np.roots([1, 1.636, 8.185])],
      [-1.773e5, -3.09e4, -420.1, -0.15, -0.02494], 2881.1)
KZ = ([-1.2e4, -606.9, *np.roots([1, 0.5597, 4.354])],
      [-3.892e4, -15.38, -1.2, *np.roots([1, 2.957e4, 3.585e8])], 3.8912e5)

W_X = Weights.from_params(a=0.01, m=2.0, w0=160.0, max_control=10.0)  # corrected A
W_Y = Weights.from_params(a=0.001, m=2.0, w0=150.0, max_control=10.0, w0_t=180.0)
W_Z = Weights.from_params(a=0.01, m=2.0, w0=120.0, max_control=10.0)

GRID = np.logspace(-2, 5, 2000)


def _max_db(result, zpk):
    _, ref = scipy.signal.freqs_zpk(*zpk, GRID)
    got = result.controller.freqresp(GRID)
    return float(np.max(np.abs(20 * np.log10(np.abs(got) / np.abs(ref)))))


@pytest.fixture(scope="module")
def res_z():
    return synthesize(*GZ, W_Z, gamma_factor=1.00152)


@pytest.fixture(scope="module")
def res_x():
    return synthesize(*GX, W_X, gamma_factor=1.0015)


def test_weights_from_params_are_the_stated_ones():
    # Z: Ws = 0.5(s+240)/(s+1.2), W2 = 1/10, Wt = 100(s+60)/(s+1.2e4)
    assert W_Z.ws[0] == pytest.approx((0.5, 120.0))
    assert W_Z.ws[1] == pytest.approx((1.0, 1.2))
    assert W_Z.w2 == ((0.1,), (1.0,))
    num, den = W_Z.wt
    assert np.array(num) / den[0] == pytest.approx([100.0, 6000.0])
    assert np.array(den) / den[0] == pytest.approx([1.0, 1.2e4])
    # Y: Ws with w0 = 150, Wt with w0 = 180: 1000(s+90)/(s+1.8e5)
    num, den = W_Y.wt
    assert np.array(num) / den[0] == pytest.approx([1000.0, 9e4])
    assert np.array(den) / den[0] == pytest.approx([1.0, 1.8e5])
    # explicit weights give the same thing
    wz = Weights.from_zpk(([-240.0], [-1.2], 0.5), 0.1, ([-60.0], [-1.2e4], 100.0))
    assert wz.wt[0] == pytest.approx((100.0, 6000.0))
    assert wz.ws[0] == pytest.approx((0.5, 120.0))
    wt = Weights.from_tf(([0.5, 120.0], [1.0, 1.2]), 0.1, ([100.0, 6000.0], [1.0, 1.2e4]))
    assert wt.ws == W_Z.ws
    assert wt.w2 == W_Z.w2


def test_z_reproduces_published_kz(res_z):
    assert res_z.gamma_opt == pytest.approx(1.11248, rel=1e-4)
    assert res_z.gamma == pytest.approx(1.00152 * res_z.gamma_opt, rel=1e-12)
    assert res_z.achieved_norm <= res_z.gamma * 1.01
    assert res_z.achieved_norm == pytest.approx(res_z.gamma, rel=1e-4)
    max_db = _max_db(res_z, KZ)
    assert max_db < 0.1
    docs = [Path(__file__).resolve().parents[2] / f
            for f in ("README.md", "docs/user-guide.md", "docs/results.md")]
    readme = " ".join("\n".join(d.read_text() for d in docs).split())
    assert (f"at {res_z.gamma / res_z.gamma_opt:.4f} x gamma_opt it reproduces the published Kz "
            f"within {max_db:.3f} dB over 1e-2..1e5 rad/s") in readme
    assert res_z.gain == pytest.approx(3.8912e5, rel=5e-3)
    assert res_z.controller.order == 5


def test_x_corrected_weights_reproduce_published_kx(res_x):
    assert res_x.gamma_opt == pytest.approx(1.10697, rel=1e-4)
    assert res_x.achieved_norm <= res_x.gamma * 1.01
    assert _max_db(res_x, KX) < 0.05  # measured 0.022 dB
    fast = np.max(np.abs(res_x.poles))
    assert fast == pytest.approx(5.693e7, rel=1e-3)


def test_y_matches_only_far_above_gamma_opt():
    near = synthesize(*GY, W_Y, gamma_factor=1.002)
    far = synthesize(*GY, W_Y, gamma_factor=1.43)
    assert _max_db(near, KY) > 20.0
    assert _max_db(far, KY) < 0.25  # measured 0.155 dB
    assert far.achieved_norm <= far.gamma * 1.01


def test_default_factor_is_verified():
    r = synthesize(*GZ, W_Z)
    assert r.gamma == pytest.approx(1.002 * r.gamma_opt)
    assert r.achieved_norm <= r.gamma * 1.01
    assert r.elapsed_s > 0.0  # measured; its size is a timing figure (benchmarks/ only)


def test_round_trip_file(tmp_path, res_x, res_z):
    path = write_controller_file({"x": res_x, "z": res_z}, tmp_path / "syn.yaml")
    assert not list(tmp_path.glob(".*tmp"))  # temp file renamed away
    ks = load_controller_file(path)
    assert set(ks) == {"x", "z"}
    for ax, r in (("x", res_x), ("z", res_z)):
        np.testing.assert_allclose(ks[ax].freqresp(GRID), r.controller_si.freqresp(GRID),
                                   rtol=1e-12)


def test_gamma_below_optimum_is_refused():
    with pytest.raises(SynthesisError, match="sb10ad failed"):
        synthesize(*GZ, W_Z, gamma=1.0)


def test_broken_controller_is_refused(monkeypatch):
    real = synthesis._run_limited

    def claims_too_small_gamma(p, factor, gamma, limit):
        gopt, g, k, rcond = real(p, factor, gamma, limit)
        return gopt, g / 1.2, k, rcond

    monkeypatch.setattr(synthesis, "_run_limited", claims_too_small_gamma)
    with pytest.raises(SynthesisError, match="exceeds gamma"):
        synthesize(*GZ, W_Z)


def test_time_limit():
    with pytest.raises(TimeoutError, match="did not finish within"):
        synthesize(*GZ, W_Z, time_limit_s=1e-4)
