"""Tests for the modal LTI realisation (mill_common.lti), checked against scipy.signal."""

import math

import numpy as np
import pytest
import scipy.signal as sig

from mill_common.lti import ModalSystem, modal_from_ss, modal_from_tf, modal_from_zpk

# The published H-infinity controllers (thesis chapter 3), zero-pole-gain form.
KX_Z = [-1.6e4, -0.2173, -0.009474]
KX_P = [-5.693e7, -5.266e4, -1.6, -0.0244]
KX_K = 5.2563e5
KZ_Z = [-1.2e4, -606.9, *np.roots([1.0, 0.5597, 4.354])]
KZ_P = [-3.892e4, -15.38, -1.2, *np.roots([1.0, 2.957e4, 3.585e8])]
KZ_K = 3.8912e5
CONTROLLERS = {"Kx": (KX_Z, KX_P, KX_K), "Kz": (KZ_Z, KZ_P, KZ_K)}

W_WIDE = np.logspace(-3, 8, 400)


def dense_freqresp(a, b, c, d, points):
    """C (pI - A)^-1 B + D at each point p (s or z), from dense matrices."""
    n = a.shape[0]
    eye = np.eye(n)
    d = np.asarray(d).reshape(-1)[0]
    return np.array([(c @ np.linalg.solve(p * eye - a, b)).item() + d for p in points])


def step_all(stepper, u):
    return np.array([stepper.step(float(x)) for x in u])


def max_rel(a, b):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b)) / np.abs(np.asarray(b))))


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_freqresp_matches_scipy_zpk(name):
    z, p, k = CONTROLLERS[name]
    m = modal_from_zpk(z, p, k)
    assert m.order == len(p)
    assert not m.is_discrete
    _, h = sig.freqs_zpk(z, p, k, W_WIDE)
    assert max_rel(m.freqresp(W_WIDE), h) < 1e-10


def test_block_structure_real_and_complex_poles():
    kx = modal_from_zpk(*CONTROLLERS["Kx"])
    assert [b.order for b in kx.blocks] == [1, 1, 1, 1]
    # blocks are sorted slowest first
    assert np.allclose([b.a[0, 0] for b in kx.blocks], [-0.0244, -1.6, -5.266e4, -5.693e7],
                       rtol=1e-15)
    kz = modal_from_zpk(*CONTROLLERS["Kz"])
    assert sorted(b.order for b in kz.blocks) == [1, 1, 1, 2]
    assert np.allclose(np.sort_complex(kz.poles()), np.sort_complex(np.array(KZ_P)), rtol=1e-12)
    # relative degree 1: no feedthrough
    assert kx.d == 0.0 and kz.d == 0.0


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_dcgain_hand_formula(name):
    z, p, k = CONTROLLERS[name]
    hand = k * np.prod(-np.array(z)) / np.prod(-np.array(p))
    assert abs(hand.imag) < 1e-12 * abs(hand)
    m = modal_from_zpk(z, p, k)
    assert m.dcgain() == pytest.approx(hand.real, rel=1e-12)


def test_dcgain_kx_written_out():
    hand = 5.2563e5 * 1.6e4 * 0.2173 * 0.009474 / (5.693e7 * 5.266e4 * 1.6 * 0.0244)
    assert modal_from_zpk(*CONTROLLERS["Kx"]).dcgain() == pytest.approx(hand, rel=1e-12)
    assert hand == pytest.approx(1.4793e-4, rel=1e-4)


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
@pytest.mark.parametrize("rate", [1000.0, 10000.0])
@pytest.mark.parametrize("method,scipy_method", [("zoh", "zoh"), ("tustin", "bilinear")])
def test_discretize_matches_cont2discrete(name, rate, method, scipy_method):
    m = modal_from_zpk(*CONTROLLERS[name])
    dt = 1.0 / rate
    md = m.discretize(dt, method)
    assert md.is_discrete and md.dt == dt and md.order == m.order
    a, b, c, d = m.to_ss()
    ad, bd, cd, dd, _ = sig.cont2discrete((a, b, c, d), dt, method=scipy_method)
    # frequency responses below Nyquist
    w = np.logspace(-3, math.log10(math.pi * rate) - 0.01, 200)
    href = dense_freqresp(ad, bd, cd, dd, np.exp(1j * w * dt))
    assert max_rel(md.freqresp(w), href) < 1e-9
    # eigenvalues of the discrete matrices
    ev_ref = np.sort_complex(np.linalg.eigvals(ad))
    ev = np.sort_complex(md.poles())
    assert np.max(np.abs(ev - ev_ref)) < 1e-12
    # poles are exp(p dt) (both methods map the same way only for ZOH)
    if method == "zoh":
        assert np.max(np.abs(ev - np.sort_complex(np.exp(m.poles() * dt)))) < 1e-12
    else:
        p = m.poles()
        expect = (1 + 0.5 * dt * p) / (1 - 0.5 * dt * p)
        assert np.max(np.abs(ev - np.sort_complex(expect))) < 1e-12
    # both methods keep the DC gain (s = 0 maps to z = 1)
    assert md.dcgain() == pytest.approx(m.dcgain(), rel=1e-9)
    assert md.d == pytest.approx(float(dd[0, 0]), rel=1e-12, abs=1e-300)


def test_tustin_maps_kx_fast_pole_near_minus_one():
    """The thesis: at 1 kHz, Tustin maps Kx's 5.7e7 rad/s pole to z = -0.99993; ZOH to ~0."""
    m = modal_from_zpk(*CONTROLLERS["Kx"])
    zt = np.min(m.discretize(1e-3, "tustin").poles().real)
    assert zt == pytest.approx(-0.99993, abs=1e-5)
    zz = m.discretize(1e-3, "zoh").poles()
    assert np.min(np.abs(zz)) < 1e-20


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
@pytest.mark.parametrize("method,scipy_method", [("zoh", "zoh"), ("tustin", "bilinear")])
def test_stepper_matches_dlsim(name, method, scipy_method):
    m = modal_from_zpk(*CONTROLLERS[name])
    dt = 1e-3
    md = m.discretize(dt, method)
    ssd = sig.cont2discrete(m.to_ss(), dt, method=scipy_method)
    u = np.random.default_rng(3).standard_normal(1500)
    _, y, _ = sig.dlsim(ssd, u)
    y = y[:, 0]
    ym = step_all(md.stepper(), u)
    assert np.max(np.abs(ym - y)) <= 1e-12 * np.max(np.abs(y))
    # the ZOH system of a strictly proper controller has no feedthrough: y_0 = 0
    if method == "zoh":
        assert ym[0] == 0.0


def test_stepper_output_update_convention_and_reset():
    # first order: x' = -x + u, discretised; check y_k = C x_k + D u_k and x_{k+1} = A x + B u
    md = modal_from_tf([1.0, 3.0], [1.0, 1.0]).discretize(0.1, "zoh")  # (s+3)/(s+1)
    a, b, c, d = md.to_ss()
    st = md.stepper()
    assert st.state() == [0.0]
    assert st.output(2.0) == pytest.approx(d[0, 0] * 2.0, rel=1e-15)
    st.update(2.0)
    assert st.state()[0] == pytest.approx(b[0, 0] * 2.0, rel=1e-15)
    y1 = st.step(-1.0)
    assert y1 == pytest.approx(c[0, 0] * b[0, 0] * 2.0 + d[0, 0] * -1.0, rel=1e-14)
    assert d[0, 0] == pytest.approx(1.0)
    st.reset()
    assert st.state() == [0.0]
    assert st.step(1.0) == d[0, 0]


def test_stepper_bit_reproducible():
    md = modal_from_zpk(*CONTROLLERS["Kz"]).discretize(1e-4, "tustin")
    u = np.random.default_rng(5).standard_normal(300).tolist()
    s1, s2 = md.stepper(), md.stepper()
    y1 = [s1.step(x) for x in u]
    y2 = [s2.step(x) for x in u]
    assert y1 == y2
    s1.reset()
    assert [s1.step(x) for x in u] == y1


def test_repeated_poles_dense_block_matches_scipy():
    z, p, k = [-1.0], [-2.0, -2.0, -5.0], 3.0
    m = modal_from_zpk(z, p, k)
    assert [b.order for b in m.blocks] == [3]
    assert m.dcgain() == pytest.approx(3.0 * 1.0 / (4.0 * 5.0), rel=1e-12)
    w = np.logspace(-2, 4, 120)
    _, h = sig.freqs_zpk(z, p, k, w)
    assert max_rel(m.freqresp(w), h) < 1e-10
    assert np.allclose(np.sort(m.poles().real), [-5.0, -2.0, -2.0], atol=1e-6)
    # same from polynomial coefficients (np.roots splits the double root slightly)
    mt = modal_from_tf([3.0, 3.0], np.poly(p))
    assert [b.order for b in mt.blocks] == [3]
    assert max_rel(mt.freqresp(w), h) < 1e-9
    # discretised and stepped, against scipy's own realisation
    dt = 0.01
    md = m.discretize(dt, "zoh")
    u = np.random.default_rng(1).standard_normal(500)
    _, y, _ = sig.dlsim(sig.cont2discrete(sig.zpk2ss(z, p, k), dt, "zoh"), u)
    ym = step_all(md.stepper(), u)
    assert np.max(np.abs(ym - y[:, 0])) <= 1e-12 * np.max(np.abs(y))


def test_repeated_poles_mixed_with_complex_pair():
    z = [-1.0]
    p = [-3.0, -3.0, -1.0 + 4.0j, -1.0 - 4.0j]
    m = modal_from_zpk(z, p, 7.0)
    w = np.logspace(-2, 3, 80)
    _, h = sig.freqs_zpk(z, p, 7.0, w)
    assert max_rel(m.freqresp(w), h) < 1e-10
    md = m.discretize(0.05, "tustin")
    ssd = sig.cont2discrete(sig.zpk2ss(z, p, 7.0), 0.05, "bilinear")
    wd = np.logspace(-2, math.log10(math.pi / 0.05) - 0.01, 60)
    href = dense_freqresp(*ssd[:4], np.exp(1j * wd * 0.05))
    # |H| falls to 3e-11 near Nyquist (Tustin puts the excess zeros at z = -1)
    assert max_rel(md.freqresp(wd), href) < 1e-8


def test_modal_from_ss_random_stable():
    rng = np.random.default_rng(11)
    n = 6
    a = rng.standard_normal((n, n))
    a -= (np.max(np.linalg.eigvals(a).real) + 0.5) * np.eye(n)  # stable
    b = rng.standard_normal((n, 1))
    c = rng.standard_normal((1, n))
    d = 0.7
    m = modal_from_ss(a, b, c, d)
    assert m.order == n and m.d == d
    assert np.allclose(np.sort_complex(m.poles()), np.sort_complex(np.linalg.eigvals(a)),
                       rtol=1e-10, atol=1e-12)
    w = np.logspace(-3, 4, 150)
    href = dense_freqresp(a, b, c, d, 1j * w)
    assert max_rel(m.freqresp(w), href) < 1e-10
    assert m.dcgain() == pytest.approx((c @ np.linalg.solve(-a, b)).item() + d, rel=1e-10)
    dt = 0.02
    ssd = sig.cont2discrete((a, b, c, np.array([[d]])), dt, "zoh")
    u = rng.standard_normal(400)
    _, y, _ = sig.dlsim(ssd, u)
    ym = step_all(m.discretize(dt, "zoh").stepper(), u)
    assert np.max(np.abs(ym - y[:, 0])) <= 1e-12 * np.max(np.abs(y))


def test_modal_from_ss_defective_matrix_kept_dense():
    a = np.array([[-2.0, 1.0], [0.0, -2.0]])  # Jordan block
    b = np.array([0.0, 1.0])
    c = np.array([1.0, 0.0])
    m = modal_from_ss(a, b, c, 0.0)
    assert [blk.order for blk in m.blocks] == [2]
    w = np.logspace(-2, 3, 50)
    assert max_rel(m.freqresp(w), 1.0 / (1j * w + 2.0) ** 2) < 1e-12


@pytest.mark.parametrize("name,cutoff,order", [("Kx", 1e4, 2), ("Kz", 1e3, 2)])
def test_residualize_keeps_dcgain_drops_fast_modes(name, cutoff, order):
    m = modal_from_zpk(*CONTROLLERS[name])
    r = m.residualize_above(cutoff)
    assert r.order == order
    assert np.all(np.abs(r.poles()) <= cutoff)
    assert r.dcgain() == pytest.approx(m.dcgain(), rel=1e-12)
    # the removed blocks' static gains went into the feedthrough
    removed = [b for b in m.blocks if np.max(np.abs(np.linalg.eigvals(b.a))) > cutoff]
    moved = sum(-(b.c @ np.linalg.solve(b.a, b.b)) for b in removed)
    assert r.d == pytest.approx(m.d + moved, rel=1e-12)
    assert r.d != 0.0
    # kept blocks are untouched
    kept = [b for b in m.blocks if np.max(np.abs(np.linalg.eigvals(b.a))) <= cutoff]
    assert all(np.array_equal(k.a, rb.a) and np.array_equal(k.c, rb.c)
               for k, rb in zip(kept, r.blocks))


def test_residualize_kx_close_below_bandwidth():
    m = modal_from_zpk(*CONTROLLERS["Kx"])
    r = m.residualize_above(1e4)
    w = np.logspace(-3, 2, 100)
    assert max_rel(r.freqresp(w), m.freqresp(w)) < 0.01
    assert sorted(r.poles().real) == pytest.approx([-1.6, -0.0244], rel=1e-15)


def test_residualize_well_separated_modes():
    # 1/((s+1)(s/1e6+1)): removing the 1e6 mode leaves ~1/(s+1) to 1e-5 below 10 rad/s
    m = modal_from_zpk([], [-1.0, -1e6], 1e6)
    r = m.residualize_above(1e3)
    assert r.order == 1
    assert r.dcgain() == pytest.approx(1.0, rel=1e-12)
    w = np.logspace(-3, 1, 40)
    assert max_rel(r.freqresp(w), 1.0 / (1j * w + 1.0)) < 2e-5
    assert m.residualize_above(1e7).order == 2  # nothing above the cutoff


def test_improper_refused():
    with pytest.raises(ValueError, match="improper"):
        modal_from_zpk([-1.0, -2.0], [-3.0], 1.0)
    with pytest.raises(ValueError, match="improper"):
        modal_from_tf([1.0, 2.0, 3.0], [1.0, 4.0])


def test_biproper_feedthrough():
    # (2s + 6)/(s + 1) = 2 + 4/(s + 1)
    for m in (modal_from_tf([2.0, 6.0], [1.0, 1.0]), modal_from_zpk([-3.0], [-1.0], 2.0)):
        assert m.d == pytest.approx(2.0, rel=1e-15)
        assert m.dcgain() == pytest.approx(6.0, rel=1e-14)
        assert abs(m.freqresp(np.array([1e9]))[0] - 2.0) < 1e-8


def test_invalid_inputs_refused():
    with pytest.raises(ValueError, match="conjugate"):
        modal_from_zpk([], [-1.0 + 2.0j, -3.0], 1.0)
    with pytest.raises(ValueError, match="finite"):
        modal_from_zpk([], [-1.0], float("nan"))
    with pytest.raises(ValueError, match="finite"):
        modal_from_tf([1.0], [1.0, float("inf")])
    with pytest.raises(ValueError):
        modal_from_tf([1.0], [0.0, 0.0])
    m = modal_from_tf([1.0], [1.0, 1.0])
    with pytest.raises(ValueError, match="discretise"):
        m.stepper()
    with pytest.raises(ValueError, match="unknown discretisation"):
        m.discretize(0.1, "euler")
    for dt in (0.0, -1.0, float("inf"), float("nan")):
        with pytest.raises(ValueError, match="sample period"):
            m.discretize(dt)
    md = m.discretize(0.1)
    with pytest.raises(ValueError, match="already discrete"):
        md.discretize(0.1)
    with pytest.raises(ValueError, match="residualise"):
        md.residualize_above(1.0)


def test_integrator_dcgain_inf_and_zero_system():
    assert modal_from_zpk([], [0.0], 1.0).dcgain() == math.inf
    assert modal_from_zpk([], [0.0], 1.0).discretize(0.1, "zoh").dcgain() == math.inf
    zero = modal_from_tf([0.0], [1.0, 2.0])
    assert zero.order == 0 and zero.dcgain() == 0.0
    static = modal_from_zpk([], [], 4.5)
    assert isinstance(static, ModalSystem) and static.order == 0 and static.dcgain() == 4.5
    assert static.discretize(0.01).stepper().step(2.0) == 9.0


def test_scaled():
    m = modal_from_zpk(*CONTROLLERS["Kz"])
    s = m.scaled(1e-6)
    w = np.logspace(-2, 6, 50)
    assert max_rel(s.freqresp(w), 1e-6 * m.freqresp(w)) < 1e-12
    assert s.dcgain() == pytest.approx(1e-6 * m.dcgain(), rel=1e-14)


# Thesis machine plants, input V, output um (chapter 2), converted to m/V.
PLANTS = {
    "x": ([5.693e4, 1389.0], [1.0, 0.2268, 0.002058]),
    "y": ([5.48e5, 1.367e4], [1.0, 1.644, 8.198, 0.06571]),
    "z": ([3.556e5, 5.468e6], [1.0, 607.5, 344.0, 2643.0]),
}


@pytest.mark.parametrize("axis", sorted(PLANTS))
def test_plant_dcgain_and_discrete_poles(axis):
    num_um, den = PLANTS[axis]
    num = [c * 1e-6 for c in num_um]
    m = modal_from_tf(num, den)
    assert m.dcgain() == pytest.approx(num_um[-1] / den[-1] * 1e-6, rel=1e-12)
    w = np.logspace(-4, 5, 100)
    _, h = sig.freqs(num, den, w)
    assert max_rel(m.freqresp(w), h) < 1e-10
    dt = 1e-3
    md = m.discretize(dt, "zoh")
    assert np.max(np.abs(np.sort_complex(md.poles()) - np.sort_complex(np.exp(m.poles() * dt)))) \
        < 1e-14
    assert md.d == 0.0
    assert md.dcgain() == pytest.approx(m.dcgain(), rel=1e-9)


def test_plant_x_dcgain_number():
    m = modal_from_tf([5.693e4 * 1e-6, 1389.0 * 1e-6], [1.0, 0.2268, 0.002058])
    assert m.dcgain() == pytest.approx(1389.0 / 0.002058 * 1e-6, rel=1e-12)
    assert m.dcgain() == pytest.approx(0.674927, rel=1e-6)  # m/V
    assert sorted(m.poles().real) == pytest.approx([-0.2173, -0.0095], abs=1e-4)
