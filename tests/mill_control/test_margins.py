"""The gate's loop margins against python-control's `stability_margins`.

On the shipped loops (published H-infinity and the source's PID, sampled at 1 kHz) and on a
torture table modelled on python-control's own margin tests (its continuous cases, sampled
here with Tustin, since the gate judges discrete loops): gain margin, phase margin, the
modulus margin min |1 + L|, and the crossover that goes with each. python-control reads
margins off an interpolated frequency response, so it gets a grid that is dense where the
loops resonate (the gate's own grid, 20 times finer).
"""

from __future__ import annotations

import math
import warnings

import control as ct
import numpy as np
import pytest

from mill_common.lti import freqresp_ss
from mill_control.gate import check_axis
from mill_control.margins import loop_margins, margin_grid
from mill_control.pid import pid_system
from mill_control.specs import build_axis_controller
from mill_sim.scenario import load_scenario

DT = 1e-3


def _pc_margins(loop_ss: ct.StateSpace, poles: np.ndarray) -> tuple[float, ...]:
    """python-control's (GM, PM, SM, wpc, wgc, wms) on a grid dense near resonances."""
    w = margin_grid(loop_ss.dt, poles)
    fine = np.unique(np.concatenate([np.geomspace(w[i], w[i + 1], 4)
                                     for i in range(len(w) - 1)]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return tuple(float(v) for v in ct.stability_margins(ct.frd(loop_ss, fine)))


def _shipped_loops():
    hinf, ccpid = load_scenario("thesis_hinf"), load_scenario("thesis_ccpid")
    for scn in (hinf, ccpid):
        for a in "xyz":
            plant = scn.machine.axes[a].discrete(1000.0)
            if scn is ccpid:
                ctrl = pid_system(scn.controller.axes[a], DT)
            else:
                ctrl = build_axis_controller(scn.controller, a, 1000.0, 10.0).discrete
            yield f"{scn.name}-{a}", plant, ctrl


SHIPPED = list(_shipped_loops())


@pytest.mark.parametrize("name,plant,ctrl", SHIPPED, ids=[s[0] for s in SHIPPED])
def test_shipped_loop_margins_match_python_control(name, plant, ctrl):
    poles = np.concatenate([plant.poles(), ctrl.poles()])
    ours = loop_margins(lambda w: ctrl.freqresp(w) * plant.freqresp(w), DT, poles)
    loop = ct.series(ct.ss(*ctrl.to_ss(), DT), ct.ss(*plant.to_ss(), DT))
    gm, pm, sm, wpc, wgc, _ = _pc_margins(loop, poles)
    assert ours.phase_margin_deg == pytest.approx(pm, abs=1e-3)
    assert ours.crossover_rad_s == pytest.approx(wgc, rel=1e-4)
    if math.isfinite(gm):
        assert 10 ** (ours.gain_margin_db / 20) == pytest.approx(gm, rel=1e-3)
        assert ours.phase_crossover_rad_s == pytest.approx(wpc, rel=1e-4)
    else:  # python-control does not count L(-1) < 0 at Nyquist itself as a crossing
        assert ours.phase_crossover_rad_s == pytest.approx(math.pi / DT)
    if math.isfinite(sm):
        assert ours.modulus_margin == pytest.approx(sm, rel=1e-3)
    else:  # python-control's SM is only at interior minima of |1 + L|; ours is the minimum
        h = ctrl.freqresp(margin_grid(DT, poles)) * plant.freqresp(margin_grid(DT, poles))
        assert ours.modulus_margin == pytest.approx(float(np.min(np.abs(1 + h))), rel=1e-6)


def test_gate_reports_the_modulus_margin_of_the_shipped_loops():
    """The gate's report (check_axis) carries the same figure, and the summary prints it."""
    for name, plant, ctrl in SHIPPED:
        rep = check_axis(plant, ctrl, axis=name[-1])
        f = rep.axes[name[-1]]
        ref = loop_margins(lambda w, c=ctrl, p=plant: c.freqresp(w) * p.freqresp(w), DT,
                           np.concatenate([plant.poles(), ctrl.poles()]))
        assert f.modulus_margin == pytest.approx(ref.modulus_margin, rel=1e-12)
        assert f"modulus margin {f.modulus_margin:.3f}" in rep.summary()
    # the published X loop: its closest approach to -1 is the Tustin mode near Nyquist
    x = check_axis(SHIPPED[0][1], SHIPPED[0][2], axis="x").axes["x"]
    assert x.modulus_margin == pytest.approx(0.73742, abs=1e-5)


s = ct.TransferFunction.s
# python-control's margin_test.py systems (continuous), sampled here at 10 ms (Tustin).
TORTURE = [
    ("no-crossings", ct.tf([1, 2], [1, 2, 3])),
    ("third-order", ct.tf([1], [1, 2, 3, 4])),
    ("state-space", ct.ss([[1.0, 4.0], [3.0, 2.0]], [[1.0], [-4.0]], [[1.0, 0.0]], [[0.0]])),
    ("three-crossings", (8.75 * (4 * s**2 + 0.4 * s + 1)) / ((100 * s + 1) * (s**2 + 0.22 * s + 1))
     / (s**2 / 10.0**2 + 2 * 0.04 * s / 10.0 + 1)),
    ("first-order", 1 / (1 + s)),
    ("lead", 3 * (10 + s) / (2 + s)),
    ("non-minimum-phase", 0.01 * (10 - s) / (2 + s) / (1 + s)),
    ("integrator-lag", ct.tf([200.0], [1.0, 21.0, 20.0, 0.0])),
]


@pytest.mark.parametrize("name,sys_", TORTURE, ids=[t[0] for t in TORTURE])
def test_torture_table_matches_python_control(name, sys_):
    dt = 0.01
    d = ct.ss(ct.c2d(ct.ss(sys_), dt, method="tustin"))
    a, b, c, dd = (np.asarray(m, float) for m in (d.A, d.B, d.C, d.D))
    poles = np.linalg.eigvals(a) if a.size else np.zeros(0)

    def loop(w: np.ndarray) -> np.ndarray:
        return freqresp_ss((a, b, c, dd), w, dt)[:, 0, 0]

    ours = loop_margins(loop, dt, poles)
    gm, pm, sm, wpc, wgc, wms = _pc_margins(d, poles)
    if math.isfinite(pm):
        assert ours.phase_margin_deg == pytest.approx(pm, abs=1e-3)
        assert ours.crossover_rad_s == pytest.approx(wgc, rel=1e-4)
    else:
        assert math.isinf(ours.phase_margin_deg) and math.isnan(ours.crossover_rad_s)
    if math.isfinite(gm) and wpc < 0.999 * math.pi / dt:
        assert 10 ** (ours.gain_margin_db / 20) == pytest.approx(gm, rel=1e-3)
        assert ours.phase_crossover_rad_s == pytest.approx(wpc, rel=1e-4)
    if math.isfinite(sm):
        assert ours.modulus_margin == pytest.approx(sm, rel=1e-3)
        assert ours.modulus_rad_s == pytest.approx(wms, rel=1e-2)


def test_phase_margin_and_crossover_come_from_the_same_crossing():
    """Three gain crossovers (python-control's 'three-crossings' case): the reported PM is
    the one nearest -1 and the crossover is that crossing's, not the largest frequency."""
    dt = 0.01
    sys_ = TORTURE[3][1]
    d = ct.ss(ct.c2d(ct.ss(sys_), dt, method="tustin"))
    a, b, c, dd = (np.asarray(m, float) for m in (d.A, d.B, d.C, d.D))

    def loop(w: np.ndarray) -> np.ndarray:
        return freqresp_ss((a, b, c, dd), w, dt)[:, 0, 0]

    m = loop_margins(loop, dt, np.linalg.eigvals(a))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # it falls back to its 'frd' method here
        _, pms, _, _, wcs, _ = ct.stability_margins(d, returnall=True)
    assert len(wcs) == 3
    j = int(np.argmin(np.abs(pms)))
    assert m.phase_margin_deg == pytest.approx(pms[j], abs=1e-2)
    assert m.crossover_rad_s == pytest.approx(wcs[j], rel=1e-3)
    assert m.crossover_rad_s < max(wcs) * 0.99  # the old code paired it with the largest
