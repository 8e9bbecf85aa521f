"""The general floor under tones (mill_sim.floor): any model, any tones, any axis."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from mill_sim.floor import ToneSpec, contour_floor
from mill_sim.scenario import load_scenario


@pytest.fixture(scope="module")
def scn():
    return load_scenario("contour_best_disturbed")


def _floor(scn, machine, tones):
    return contour_floor(machine, np.asarray(scn.trajectory.position),
                         np.asarray(scn.trajectory.tangent), scn.rate_hz, tones)


def test_axes_that_can_cancel_leave_no_floor(scn):
    f = _floor(scn, scn.machine, [ToneSpec(75.0, (100e-6, 100e-6, 0.0))])
    assert f.contour_um == 0.0 and f.axes["y"].cancel_v == pytest.approx(1.025, abs=1e-3)
    small = _floor(scn, scn.machine, [ToneSpec(75.0, (0.0, 0.0, 50e-6))])  # 6.3 V on Z
    assert small.contour_um == 0.0


def test_a_harmonic_shares_the_period_and_its_phase_counts(scn):
    one = _floor(scn, scn.machine, [ToneSpec(75.0, (0.0, 0.0, 100e-6))]).contour_um
    assert one == pytest.approx(5.05, abs=0.01)  # the README's floor
    with3 = [ToneSpec(75.0, (0.0, 0.0, 100e-6)), ToneSpec(225.0, (0.0, 0.0, 30e-6))]
    f = _floor(scn, scn.machine, with3)
    shifted = [with3[0], ToneSpec(225.0, (0.0, 0.0, 30e-6), (0.0, 0.0, np.pi))]
    g = _floor(scn, scn.machine, shifted)
    assert f.contour_um > one and g.contour_um > one and f.contour_um != g.contour_um


def test_a_weaker_z_raises_the_floor(scn):
    z = scn.machine.axes["z"]
    weak = replace(scn.machine, axes={**scn.machine.axes,
                                      "z": replace(z, num=tuple(0.8 * c for c in z.num))})
    tone = [ToneSpec(75.0, (100e-6,) * 3)]
    assert _floor(scn, weak, tone).contour_um > _floor(scn, scn.machine, tone).contour_um + 1
