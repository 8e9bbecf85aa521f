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


def test_a_run_from_rest_counts_its_start(scn):
    """A tone every axis can cancel leaves no steady floor; a run that starts at rest with
    it at its peak keeps the first tick's contour error (the disturbance itself: no input
    reaches the encoder before tick 1), and little when it starts at a zero crossing. The
    start is solved with the exact contour error: the circle starts along (0, -1, -1) /
    sqrt 2, so the equal errors of Y and Z lie along the path and only X's counts (per axis,
    sum (1 - t_i^2) e_i^2 would count Y's and Z's too: 2.47 um)."""
    pos, tan = np.asarray(scn.trajectory.position), np.asarray(scn.trajectory.tangent)
    assert tan[0] == pytest.approx([0.0, -np.sqrt(0.5), -np.sqrt(0.5)])
    peak = _floor(scn, scn.machine, [ToneSpec(40.0, (100e-6,) * 3, (np.pi / 2,) * 3)])
    d0 = np.full(3, 100.0)  # um
    first_tick_um = np.sqrt((d0 @ d0 - (tan[0] @ d0) ** 2) / len(pos))
    assert peak.contour_um == 0.0 and first_tick_um == pytest.approx(0.988, abs=1e-3)
    assert peak.from_rest_um >= first_tick_um
    assert peak.from_rest_um == pytest.approx(0.988, abs=1e-3)
    assert peak.axes["x"].from_rest_rms_um == pytest.approx(first_tick_um, rel=1e-4)
    zero = _floor(scn, scn.machine, [ToneSpec(40.0, (100e-6,) * 3)])
    assert zero.from_rest_um < 0.05
    # the shipped floor: its start adds little at a zero crossing, more at the peak
    z0 = _floor(scn, scn.machine, [ToneSpec(75.0, (0.0, 0.0, 100e-6))])
    z90 = _floor(scn, scn.machine, [ToneSpec(75.0, (0.0, 0.0, 100e-6),
                                             (0.0, 0.0, np.pi / 2))])
    assert z0.from_rest_um == pytest.approx(5.03, abs=0.01)
    assert z90.from_rest_um == pytest.approx(5.18, abs=0.01)
    # the steady floor does not depend on the phase (up to the periodic solve's last digits)
    assert z0.contour_um == pytest.approx(z90.contour_um, rel=1e-9)
    assert z0.contour_um == pytest.approx(5.05, abs=0.01)


def test_the_start_from_rest_is_the_bounded_optimum(scn):
    """The start's inputs are the bounded least squares: on a path along X (the contour
    error is Y's and Z's) with 100 um at 75 rad/s on Z at its peak, 60 ticks, Z's residual
    is what an independent projected-gradient descent on Z alone reaches (no lower, within
    1e-4), the input within the command limit, and the first tick is the disturbance's."""
    from mill_sim.floor import pulses_from_rest, start_from_rest_m, tone_signal_m

    z = scn.machine.axes["z"]
    steps = 60
    pulses = pulses_from_rest(z, scn.rate_hz, steps)
    assert np.all(np.triu(pulses, 1) == 0.0) and np.all(np.diag(pulses) == 0.0)
    dz = tone_signal_m([ToneSpec(75.0, (0.0, 0.0, 100e-6), (0.0, 0.0, np.pi / 2))], 2,
                       np.arange(steps) / scn.rate_hz)
    d = np.column_stack([np.zeros(steps), np.zeros(steps), dz])
    along_x = np.tile([1.0, 0.0, 0.0], (steps, 1))
    r = start_from_rest_m(scn.machine, d, np.zeros((steps, 3)), along_x, scn.rate_hz)
    e = r[:, 2]
    assert e[0] == dz[0] and np.max(np.abs(r[:, 1])) < 1e-12
    e_best = float(np.sum(e * e))
    u_best = np.linalg.lstsq(pulses[1:, :-1], (e - dz)[1:], rcond=None)[0]  # its input
    u = np.zeros(steps)
    step = 1.0 / np.linalg.norm(pulses, 2) ** 2
    for _ in range(20000):
        u = np.clip(u - step * pulses.T @ (pulses @ u + dz), -10.0, 10.0)
    e_descent = float(np.sum((pulses @ u + dz) ** 2))
    assert e_best <= e_descent * (1 + 1e-6) and e_best == pytest.approx(e_descent, rel=1e-4)
    assert np.max(np.abs(u_best)) <= 10.0 + 1e-6
    assert np.sum(np.abs(u_best) > 10.0 - 1e-3) > steps // 2  # saturated most of the start


def test_a_structural_mode_leaves_the_path_input_finite(scn):
    """A mode on Y (300 rad/s, damping 0.03) puts a sampling zero outside the unit circle:
    the path's input stays bounded and its ZOH response follows the path to within 0.3 um
    (the zero's phase lag), and the floor is the shipped one's."""
    from scipy.signal import ss2tf

    from mill_sim.floor import path_input_v
    from mill_sim.machine_cases import get_case

    machine = get_case("mode_y").model
    y = machine.axes["y"]
    zeros = np.roots(np.trim_zeros(ss2tf(*y.discrete(scn.rate_hz).to_ss())[0][0], "f"))
    assert np.max(np.abs(zeros)) > 1.0
    path = np.asarray(scn.trajectory.position)[:, 1]
    u = path_input_v(y, path, scn.rate_hz)
    a, b, c, _ = y.discrete(scn.rate_hz).to_ss()
    x, out = np.zeros(a.shape[0]), np.empty(len(u))
    for k in range(len(u)):
        out[k] = float(c[0] @ x)
        x = a @ x + b[:, 0] * u[k]
    assert np.max(np.abs(u)) == pytest.approx(0.0259, abs=1e-4)
    assert np.max(np.abs(out - path)) < 0.3e-6
    f = _floor(scn, machine, [ToneSpec(75.0, (100e-6,) * 3)])
    assert f.contour_um == pytest.approx(5.05, abs=0.01)
    assert f.from_rest_um == pytest.approx(5.03, abs=0.02)


def test_the_steady_floor_alone(scn):
    """from_rest=False: the same steady floor, the from-rest figures not computed (NaN)."""
    tone = [ToneSpec(75.0, (100e-6,) * 3)]
    both = _floor(scn, scn.machine, tone)
    steady = contour_floor(scn.machine, np.asarray(scn.trajectory.position),
                           np.asarray(scn.trajectory.tangent), scn.rate_hz, tone,
                           from_rest=False)
    assert steady.contour_um == both.contour_um
    assert np.isnan(steady.from_rest_um) and np.isnan(steady.axes["z"].from_rest_rms_um)
