"""Commissioning under several tones: the internal model's fundamentals from the measured
tones, the benchmark scenario that states them, the floor of tones sharing a period, and
the identification's output-error search kept finite (nothing of LAPACK on stdout)."""

from __future__ import annotations

import numpy as np
import pytest

from mill_cli.commission_design import benchmark_text, internal_models
from mill_plant.ident_tones import Tone
from mill_sim.scenario import load_scenario, parse_scenario

RATE = 1000.0


def _tone(w: float, um: float) -> Tone:
    return Tone(w, (um * 1e-6,) * 3, (0.0,) * 3)


def test_each_tone_off_the_harmonics_gets_its_fundamental():
    tones = [_tone(75.0, 100), _tone(50.0, 60), _tone(225.0, 20), _tone(130.0, 30),
             _tone(100.0, 0.01)]  # 100 = 2 x 50, below 3 x the noise
    noise = (0.02e-6,) * 3
    got = internal_models(tones, noise, RATE)
    assert [w for w, _ in got] == [75.0, 50.0, 130.0]
    assert got[0][1] == {a: [0, 1, 3] for a in "xyz"}  # integral action with the first
    assert got[1][1] == {a: [1] for a in "xyz"} and got[2][1] == {a: [1] for a in "xyz"}
    assert internal_models([], noise, RATE) == [(1.0, {a: [0] for a in "xyz"})]


def test_the_benchmark_states_every_fundamental_and_parses_back(tmp_path):
    from mill_common.machine import write_machine_model
    from mill_control.hinf import shipped_controller_path

    scn = load_scenario("contour_best")
    model = write_machine_model(scn.machine, tmp_path / "model.yaml", "the shipped model")
    (w1, hs), *also = internal_models([_tone(50.0, 60), _tone(130.0, 30)], (0.0,) * 3, RATE)
    text = benchmark_text(model, shipped_controller_path("published_hinf"), RATE, w1, hs,
                          None, also=also)
    im = parse_scenario(text, "benchmark").controller.internal_model
    assert im.frequencies_rad_s == (50.0, 130.0)
    assert im.harmonics["z"] == (0, 1) and im.further("z") == ((130.0, (1,)),)
    assert im.harmonic_anti_windup == "auto"
    one = benchmark_text(model, shipped_controller_path("published_hinf"), RATE, w1, hs, None)
    assert parse_scenario(one, "benchmark").controller.internal_model.also == ()


@pytest.fixture(scope="module")
def circle():
    return load_scenario("contour_best_disturbed")


def _floor(scn, tones):
    from mill_sim.floor import contour_floor

    return contour_floor(scn.machine, np.asarray(scn.trajectory.position),
                         np.asarray(scn.trajectory.tangent), scn.rate_hz, tones)


def test_two_tones_each_affordable_alone_share_a_period_and_a_floor(circle):
    """Z cancels 60 um at 50 rad/s (4.9 V) or 30 um at 130 rad/s (6.8 V), not both: as
    harmonics 5 and 13 of 10 rad/s their peaks meet, and the floor is above 0."""
    from mill_sim.floor import ToneSpec

    assert _floor(circle, [ToneSpec(50.0, (0, 0, 60e-6))]).contour_um == 0.0
    assert _floor(circle, [ToneSpec(130.0, (0, 0, 30e-6))]).contour_um == 0.0
    both = _floor(circle, [ToneSpec(50.0, (60e-6,) * 3), ToneSpec(130.0, (30e-6,) * 3)])
    assert both.axes["z"].cancel_v == pytest.approx(11.66, abs=0.01)
    assert both.contour_um == pytest.approx(0.757, abs=0.01)
    assert both.axes["x"].rms_um == 0.0 and both.axes["y"].rms_um == 0.0


def test_an_overflowing_denominator_is_a_large_residual_not_a_lapack_error(capfd):
    from mill_plant.ident_output_error import (
        NONFINITE_RESIDUAL,
        SeparableModel,
        StableDenominator,
    )

    rng = np.random.default_rng(0)
    u = rng.standard_normal(2000)
    y = np.cumsum(u) * 1e-6
    model = SeparableModel([(u, y)], StableDenominator(4), 1, 1.0, 1e-3, False)
    r = model.residuals(np.array([1300.0, -1150.0, -1285.0, 1177.0]))
    assert np.all(r == NONFINITE_RESIDUAL)
    assert np.all(np.isfinite(model.residuals(np.array([0.0, -1.0, 1.0, 0.0]))))
    assert capfd.readouterr().out == ""
