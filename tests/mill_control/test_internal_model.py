"""Internal models: the resonant term's gain at its frequency, its closed-loop convergence,
and anti-windup keeping the controller state bounded under the clamp."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from mill_common.machine import load_machine_model
from mill_control.hinf import load_controller_file, shipped_controller_path
from mill_control.internal_model import PlugInController, design_bank
from mill_sim.scenario import load_scenario

RATE = 1000.0
MACHINE = load_machine_model()
HINF = load_controller_file(shipped_controller_path("published_hinf"))


def _loop(axis: str, harmonics=(0, 1), mu: float = 0.05):
    plant = MACHINE.axes[axis].discrete(RATE)
    k = HINF[axis].discretize(1.0 / RATE, "tustin")
    bank = design_bank(plant, k, 75.0, harmonics, mu, 0.01, 30.0)
    return plant, k, bank


@pytest.mark.parametrize("axis", "xyz")
def test_resonant_term_has_unbounded_gain_at_its_frequency(axis):
    """1 + R peaks without bound at 75 rad/s (a pole on the unit circle), so the loop's
    sensitivity vanishes there, and is about 1 a decade away."""
    plant, k, bank = _loop(axis, harmonics=(1,))
    r = bank.system()
    near = r.freqresp(np.array([75.0 * (1 + 1e-9)]))[0]
    assert abs(near) > 1e6
    poles = r.poles()
    assert np.allclose(np.abs(poles), 1.0, atol=1e-12)
    assert np.allclose(np.abs(np.angle(poles)), 75.0 / RATE, rtol=1e-12)
    law = PlugInController(k, bank, 10.0)
    w = np.array([75.0 * (1 + 1e-9), 750.0])
    s = 1.0 / (1.0 + law.discrete.freqresp(w) * plant.freqresp(w))
    assert abs(s[0]) < 1e-6
    l0 = k.freqresp(w[1:]) * plant.freqresp(w[1:])
    assert abs(s[1]) == pytest.approx(abs(1.0 / (1.0 + l0[0])), rel=0.1)


def test_resonator_poles_close_at_radius_about_one_minus_mu_over_two():
    """The design puts the closed-loop resonator poles at |z| = 1 - mu/2 to first order."""
    plant, k, bank = _loop("x", harmonics=(1,), mu=0.02)
    law = PlugInController(k, bank, 10.0)
    from mill_common.lti import eig_balanced, feedback_a

    poles = eig_balanced(feedback_a(plant.to_ss(), law.discrete.to_ss()))
    near = poles[np.abs(np.abs(np.angle(poles)) - 0.075) < 0.01]
    assert len(near) == 2
    assert np.abs(near) == pytest.approx(1 - 0.01, abs=2e-3)


def _open_loop_states(anti_windup: bool) -> list[float]:
    plant, k, bank = _loop("z")
    law = PlugInController(k, bank, 10.0, anti_windup=anti_windup)
    peak = []
    for i in range(20000):  # a constant 1 mm error the clamp never lets it remove
        law.step(1e-3 + 50e-6 * math.sin(0.075 * i))
        peak.append(max(abs(x) for x in law._x + law._k.state()))
    return peak


def test_anti_windup_keeps_the_state_bounded_under_the_clamp():
    with_aw = _open_loop_states(True)
    without = _open_loop_states(False)
    assert max(with_aw[10000:]) <= 1.05 * max(with_aw[:10000])  # settled, bounded
    assert without[-1] > 1.9 * without[9999] > 0  # without it the integrator winds up
    assert max(with_aw) < without[-1] / 10


def test_gate_margins_of_the_best_controller(gated):
    """Every axis loop K (1 + R) and the reference-shift cross-coupled loop pass the gate with
    PM >= 40 deg, GM >= 10 dB and a modulus margin >= 0.5 (the scenario asks 0.5);
    contour_best, whose controller and path contour_best_disturbed shares."""
    gate = gated("contour_best")
    axes, cc = gate.reports[:3], gate.reports[3]
    for rep in axes:
        for f in rep.axes.values():
            assert f.phase_margin_deg >= 40 and abs(f.gain_margin_db) >= 10
            assert f.modulus_margin >= 0.6
    for f in cc.axes.values():
        assert f.phase_margin_deg >= 30 and abs(f.gain_margin_db) >= 10
        assert f.modulus_margin >= 0.5


def test_adaptive_internal_model_finds_a_frequency_it_is_not_told():
    """contour_adaptive_disturbed: 100 um at 60 rad/s, the controller starts at 75 rad/s and
    tracks it (adaptive notch on y - G(u)); the same controller held at 75 rad/s does not."""
    from dataclasses import replace

    from mill_control.specs import build_axis_law
    from mill_sim.metrics import run_metrics
    from mill_sim.offline import simulate

    scn = load_scenario("contour_adaptive_disturbed")
    law = build_axis_law(scn.controller, "x", scn.rate_hz, scn.machine)
    assert law.feedback.frequency_rad_s == 75.0
    adaptive = run_metrics(simulate(scn).to_run_data(), scn.path)
    im = replace(scn.controller.internal_model, adaptive_band_rad_s=None)
    fixed = replace(scn, controller=replace(scn.controller, internal_model=im))
    held = run_metrics(simulate(fixed).to_run_data(), scn.path)
    assert adaptive["rms_um"]["contour"] < 3.0 < 15.0 < held["rms_um"]["contour"]
    # the estimate itself, on the X loop fed the run's measurements
    from mill_sim.offline import simulate as sim

    log = sim(scn)
    track = []
    for y, cmd in zip(log.measured, log.commands):
        law.feedback.tracker.update(y[0])
        law.feedback.tracker.applied(cmd[0][0])
        track.append(law.feedback.tracker.frequency_rad_s)
    assert law.feedback.tracker.frequency_rad_s == pytest.approx(60.0, abs=0.3)
    # README, to its printed precision: the estimate, when it stays within 5 % and 1 %, and
    # the contour error of the same controller held at 75 rad/s
    f = np.asarray(track)
    settle_s = [(np.nonzero(np.abs(f - 60.0) > tol * 60.0)[0][-1] + 1) / scn.rate_hz
                for tol in (0.05, 0.01)]
    ec_held = held["rms_um"]["contour"]
    assert ec_held == pytest.approx(23.21919798738435, rel=1e-6)
    docs = [Path(__file__).resolve().parents[2] / f
            for f in ("README.md", "docs/user-guide.md", "docs/results.md")]
    readme = " ".join("\n".join(d.read_text() for d in docs).split())
    assert (f"tracks the frequency ({f[-1]:.1f} rad/s; within 5 % after {settle_s[0]:.2f} s, "
            f"1 % after {settle_s[1]:.1f} s)") in readme
    assert f"The same controller held at 75 rad/s gives {ec_held:.1f} um;" in readme


def test_adaptive_band_keeps_every_axis_loop_stable():
    """Designs across the band 40..150 rad/s: every K (1 + R) loop is stable."""
    from mill_control.gate import closed_loop_radius

    for w in np.linspace(40.0, 150.0, 12):
        ctrls, plants = {}, {}
        for a in "xyz":
            plant = MACHINE.axes[a].discrete(RATE)
            k = HINF[a].discretize(1.0 / RATE, "tustin")
            ctrls[a] = PlugInController(k, design_bank(plant, k, float(w), (0, 1), 0.05, 0.01,
                                                       30.0), 10.0).discrete
            plants[a] = plant
        assert closed_loop_radius(plants, ctrls) < 1.0, w


def _notched_law(zeta_zero: float) -> PlugInController:
    """X's plug-in (h = 0, 1) around a K times a notch at 300 rad/s (zeros of damping
    `zeta_zero`): 0.03 leaves K unconditioned, 0.5 conditioned."""
    from mill_common.lti import modal_from_tf, series

    w = 300.0
    notch = modal_from_tf([1.0, 2 * zeta_zero * w, w * w], [1.0, 2 * 0.7 * w, w * w])
    k = series(notch.discretize(1.0 / RATE, "tustin"), HINF["x"].discretize(1.0 / RATE, "tustin"))
    bank = design_bank(MACHINE.axes["x"].discrete(RATE), k, 75.0, (0, 1), 0.05, 0.01, 30.0)
    return PlugInController(k, bank, 10.0)


def test_an_unconditioned_law_fades_its_starting_error_in():
    """With a notch (not conditioned) the law sees e - e_0 (1 + cos(pi k / N)) / 2 over
    30 ms: a starting error asks no command at tick 0, and the law is the unfaded one fed
    that error; a conditioned law steps into it."""
    from mill_control.internal_model import START_FADE_S, start_fade

    n = round(START_FADE_S * RATE)
    fade = start_fade(n)
    assert len(fade) == 30 and fade[0] == 1.0 and 0 < fade[-1] < 0.01
    err = 100e-6 + 1e-6 * np.sin(np.arange(200) * 0.1)
    law, manual = _notched_law(0.03), _notched_law(0.03)
    assert law.fade == fade
    manual.fade = ()
    u = [law.step(e)[0] for e in err]
    u_manual = [manual.step(e - (err[0] * fade[k] if k < n else 0.0))[0]
                for k, e in enumerate(err)]
    assert u == u_manual and u[0] == 0.0
    unfaded = _notched_law(0.03)
    unfaded.fade = ()
    assert abs(unfaded.step(err[0])[0]) > 0.1
    assert _notched_law(0.5).fade == ()  # conditioned: no fade
    law.reset()
    assert law.step(err[0])[0] == 0.0  # a reset starts the fade again


def test_the_batch_bank_fades_as_the_law_does():
    """LtiLawBank steps three faded plug-in laws bit for bit as the laws step themselves."""
    from mill_sim.batch_banks import LtiLawBank

    rng = np.random.default_rng(2)
    err = 50e-6 + 5e-6 * rng.normal(size=(120, 3))
    laws = [_notched_law(0.03) for _ in range(3)]
    bank = LtiLawBank([[_notched_law(0.03) for _ in range(3)]])
    for e in err:
        u_bank, _ = bank.step(e[:, None].copy(), np.zeros((3, 1)))
        u_law = [laws[j].step(float(e[j]))[0] for j in range(3)]
        assert u_bank[:, 0].tolist() == u_law
