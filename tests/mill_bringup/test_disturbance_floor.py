"""The docs' floor under the disturbance, from examples/disturbance_floor.py: the
periodic optimum of Z (5.26 um at rest, 6.29 um at the path's largest input), the run's
Ec floor (5.05 um) and the controller's ratio to it, and over the plant variations of
`millctl robust` (200 plants: about 6 s CPU) the p95 of the floor and the volts Z needs;
beside independent checks of the periodic pulse responses (the simulator's own ZOH plant
stepped into steady state) and of the bounded least squares (a feasible input bounds it).
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from mill_plant.sim import AxisPlant
from mill_sim.scenario import load_scenario

from .conftest import DOCS
from .test_golden_beyond import GOLDEN

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def ex() -> ModuleType:
    spec = importlib.util.spec_from_file_location("disturbance_floor",
                                                  ROOT / "examples" / "disturbance_floor.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def prose() -> str:
    return " ".join(DOCS.read_text().split())


def test_periodic_pulses_are_the_simulated_plant_in_steady_state(ex: ModuleType) -> None:
    """A periodic input held step by step on the simulator's ZOH plant (AxisPlant at the
    steps' rate) settles to `periodic_pulses @ u`."""
    z = load_scenario(ex.SCENARIO).machine.axes["z"]
    steps, period_s = 84, 2.0 * np.pi / 75.0
    u = np.random.default_rng(4).uniform(-9.0, 9.0, steps)
    plant = AxisPlant(z, steps / period_s)
    last = np.empty(steps)
    for _ in range(720):  # 60 s: the slowest mode (0.28 1/s) down by e^-17
        for k in range(steps):
            last[k] = plant.output()
            plant.apply(float(u[k]))
    pulses = ex.periodic_pulses(z, period_s, steps)
    assert np.allclose(pulses @ u, last, rtol=0.0, atol=1e-7 * np.max(np.abs(last)))


def test_the_path_input_drives_the_simulated_plant_along_the_path(ex: ModuleType) -> None:
    scn = load_scenario(ex.SCENARIO)
    z = scn.machine.axes["z"]
    path = np.asarray(scn.trajectory.position)[:, 2]
    u = ex.path_input_v(z, path, scn.rate_hz)
    plant = AxisPlant(z, scn.rate_hz)
    out = np.empty(len(u))
    for k, uk in enumerate(u.tolist()):
        out[k] = plant.output()
        plant.apply(uk)
    assert np.max(np.abs(out - path)) < 1e-9  # m, over a 3.5 mm stroke
    assert 0.7 < np.max(np.abs(u)) < 0.8  # V: less than the DC gain's 0.85 (the path's speed)


def test_bounded_least_squares_optimum(ex: ModuleType) -> None:
    """Unbounded enough, the input cancels the disturbance; under +-10 V its residual is
    below that of the cancelling input clipped to the bounds (a feasible input)."""
    z = load_scenario(ex.SCENARIO).machine.axes["z"]
    steps = ex.PERIOD_STEPS
    pulses = ex.periodic_pulses(z, 2.0 * np.pi / 75.0, steps)
    assert ex.periodic_optimum_m(pulses, 100e-6, 0.0, 100.0) < 1e-12
    d = 100e-6 * np.sin(2.0 * np.pi * np.arange(steps) / steps)
    clipped = np.clip(np.linalg.solve(pulses, -d), -10.0, 10.0)
    feasible = float(np.sqrt(np.mean((pulses @ clipped + d) ** 2)))
    best = ex.periodic_optimum_m(pulses, 100e-6, 0.0, 10.0)
    assert 0.0 < best < 0.8 * feasible


def test_readme_floor_of_the_nominal_plant(ex: ModuleType, prose: str,
                                          capsys: pytest.CaptureFixture) -> None:
    scn = load_scenario(ex.SCENARIO)
    f = ex.plant_floor(scn, scn.machine)
    assert f.cancel_v == pytest.approx(12.626, abs=5e-4)  # as the README's Z arithmetic
    assert (f"still leaves Ec {f.contour_um:.2f} um (X and Y cancel theirs") in prose
    assert (f"The periodic optimum of Z alone is {f.at_rest_um:.2f} um RMS with the axis at "
            f"rest and {f.at_extreme_um:.2f} um at the top and bottom of the circle, where "
            f"the path needs {f.extreme_bias_v:.2f} V on Z either way") in prose
    ours = GOLDEN["contour_best_disturbed"]["rms_um"]
    assert (f"the controller's Z error is {ours['z']:.2f} um over the run (the floor's "
            f"{f.z_um:.2f} um), and its Ec {ours['contour']:.2f} um is "
            f"{ours['contour'] / f.contour_um:.1f} x the floor") in prose
    assert ex.main(["--samples", "0"]) == 0
    out = capsys.readouterr().out
    assert f"{f.at_rest_um:.2f} um at rest" in out and f"Ec floor {f.contour_um:.2f} um" in out


def test_readme_floor_over_the_robust_plants(ex: ModuleType, prose: str) -> None:
    """The 200 plant variations `millctl robust --samples 200 --spread 0.2 --seed 0` draws."""
    floors = ex.robust_floors(load_scenario(ex.SCENARIO), 200, 0.2, 0)
    p95 = float(np.percentile([f.contour_um for f in floors], 95))
    volts = [f.cancel_v for f in floors]
    assert (f"the floor of a bounded input over such plants has a p95 of {p95:.1f} um, since "
            f"Z needs {min(volts):.1f} to {max(volts):.1f} V across them") in prose
