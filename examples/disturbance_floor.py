"""The floor under the disturbance: how small a bounded input can make the contour error.

contour_best_disturbed adds 100 um at 75 rad/s to every axis after the plant. X and Y can
cancel it (they need 0.13 V and 1.0 V); Z cannot within +-10 V (|Gzz(j75)| = 7.9 um/V: it
would need 12.6 V). The best input knows the disturbance in advance and is bounded by the
command limit: per period of the disturbance, the bounded least-squares input of the ZOH
plant in periodic steady state (`scipy.optimize.lsq_linear` over the plant's periodic
pulse responses, `PERIOD_STEPS` held steps per period, about the 1 kHz tick), around the
input the path needs there (the plant inverted on the path). Over the run X and Y track
exactly, so the contour error is Z's residual normal to the path: Ec^2 = (1 - t_z^2) e_z^2
with t the unit tangent, averaged over the path (the path turns once in 10 s, the
disturbance 120 times: each point of the path sees a periodic steady state).

    .venv/bin/python examples/disturbance_floor.py [--samples 200] [--spread 0.2] [--seed 0]

prints the nominal figures and, over the plant variations `millctl robust` samples (the
same seed, the same draws), the p95 of the floor and the range of the volts Z needs.
"""

from __future__ import annotations

import os

# One BLAS thread unless the environment sets a count (before numpy loads OpenBLAS): the
# printed figures then do not depend on the machine's core count (docs/DEVELOPING.md).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.optimize import lsq_linear
from scipy.signal import lfilter, ss2tf

from mill_common.machine import AxisModel, MachineModel
from mill_plant.disturbance import Sinusoid
from mill_sim.robust import perturb_machine
from mill_sim.scenario import Scenario, load_scenario

SCENARIO = "contour_best_disturbed"
PERIOD_STEPS = 84  # held input steps per disturbance period (83.8 ms: about 1 ms each)
BIAS_POINTS = 5  # biases from 0 to the path's largest where the periodic optimum is solved
# (a cubic spline between them: within 0.001 um of 33 points on the nominal and varied plants)
UM = 1e6


@dataclass(frozen=True)
class Floor:
    """The floor of one plant (um, V)."""

    at_rest_um: float  # periodic optimum of Z's error, zero bias
    at_extreme_um: float  # the same at the path's largest Z input
    extreme_bias_v: float  # that bias, |V| (the largest input the path needs)
    z_um: float  # Z's error over the run (RMS)
    contour_um: float  # Ec over the run (RMS)
    cancel_v: float  # the amplitude Z would need to cancel the disturbance (V)


def z_sinusoid(scn: Scenario) -> Sinusoid:
    """The scenario's sinusoidal disturbance on Z (the one the floor is about)."""
    terms = [t for t in scn.disturbances if isinstance(t, Sinusoid) and "z" in t.axes]
    if len(terms) != 1:
        raise ValueError(f"{scn.name}: expected one sinusoid on z, got {len(terms)}")
    return terms[0]


def periodic_pulses(model: AxisModel, period_s: float, steps: int) -> np.ndarray:
    """(steps, steps) m/V: the output at t_k = k h, h = period/steps, in periodic steady
    state, per volt held over [t_j, t_j + h) of every period (exact ZOH). Time-invariant
    and periodic: column j is column 0 turned by j steps (a circulant matrix)."""
    a, b, c, _ = model.continuous().discretize(period_s / steps, "zoh").to_ss()
    n = a.shape[0]
    x = np.linalg.solve(np.eye(n) - np.linalg.matrix_power(a, steps),  # the pulse of step
                        np.linalg.matrix_power(a, steps - 1) @ b[:, 0])  # 0 at t_0, periodic
    first = np.empty(steps)
    for k in range(steps):
        first[k] = float(c[0] @ x)
        x = a @ x + (b[:, 0] if k == 0 else 0.0)
    return np.column_stack([np.roll(first, j) for j in range(steps)])


def periodic_optimum_m(pulses: np.ndarray, amplitude_m: float, bias_v: float,
                       limit_v: float) -> float:
    """RMS of y + d (m) over one period for the best input in [-limit, limit] around
    `bias_v` (the bias's own output is the path's, not an error)."""
    steps = len(pulses)
    d = amplitude_m * np.sin(2.0 * np.pi * np.arange(steps) / steps)
    r = lsq_linear(pulses * UM, -d * UM, bounds=(-limit_v - bias_v, limit_v - bias_v),
                   method="bvls", tol=1e-12)
    res = pulses @ r.x + d
    return float(np.sqrt(np.mean(res * res)))


def path_input_v(model: AxisModel, z_m: np.ndarray, rate_hz: float) -> np.ndarray:
    """The input (V per tick) whose ZOH response is the path z_m (m per tick): the discrete
    plant inverted (its zeros are inside the unit circle), the relative degree as ticks of
    look-ahead."""
    num, den = ss2tf(*model.discrete(rate_hz).to_ss())
    num = np.trim_zeros(num[0], "f")
    lag = len(den) - len(num)
    ahead = np.concatenate([z_m[lag:], np.full(lag, z_m[-1])])
    return lfilter(den, num, ahead)


def plant_floor(scn: Scenario, plant: MachineModel) -> Floor:
    """The floor of `plant` on the scenario's path and Z disturbance."""
    z = plant.axes["z"]
    dist = z_sinusoid(scn)
    w = dist.frequency_rad_s
    pulses = periodic_pulses(z, 2.0 * np.pi / w, PERIOD_STEPS)
    limit = z.command_limit_v
    bias = path_input_v(z, np.asarray(scn.trajectory.position)[:, 2], scn.rate_hz)
    grid = np.linspace(0.0, float(np.max(np.abs(bias))), BIAS_POINTS)
    opt = np.array([periodic_optimum_m(pulses, dist.amplitude_m, b, limit) for b in grid])
    e_z = CubicSpline(grid, opt)(np.abs(bias))  # m per tick (the optimum is even in the bias)
    t_z = np.asarray(scn.trajectory.tangent)[:, 2]
    cancel = dist.amplitude_m / abs(complex(z.continuous().freqresp(np.array([w]))[0]))
    return Floor(opt[0] * UM, opt[-1] * UM, grid[-1], float(np.sqrt(np.mean(e_z ** 2))) * UM,
                 float(np.sqrt(np.mean((1.0 - t_z ** 2) * e_z ** 2))) * UM, cancel)


def robust_floors(scn: Scenario, samples: int, spread: float, seed: int) -> list[Floor]:
    """The floor of each plant variation `millctl robust` draws (same seed and order)."""
    rng = np.random.default_rng(seed)
    return [plant_floor(scn, perturb_machine(scn.machine, spread, rng))
            for _ in range(samples)]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=200, help="plant variations (0: none)")
    ap.add_argument("--spread", type=float, default=0.2)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    scn = load_scenario(SCENARIO)
    f = plant_floor(scn, scn.machine)
    print(f"{SCENARIO}: Z needs {f.cancel_v:.1f} V to cancel the disturbance "
          f"(limit {scn.machine.axes['z'].command_limit_v:g} V)")
    print(f"periodic optimum of Z: {f.at_rest_um:.2f} um at rest, {f.at_extreme_um:.2f} um "
          f"at the path's largest input ({f.extreme_bias_v:.2f} V)")
    print(f"over the run: Z {f.z_um:.2f} um, Ec floor {f.contour_um:.2f} um")
    if args.samples:
        floors = robust_floors(scn, args.samples, args.spread, args.seed)
        ec = np.array([x.contour_um for x in floors])
        volts = np.array([x.cancel_v for x in floors])
        print(f"over {args.samples} plants (spread {args.spread:g}, seed {args.seed}): Ec floor "
              f"p50 {np.percentile(ec, 50):.2f}, p95 {np.percentile(ec, 95):.2f}, max "
              f"{ec.max():.2f} um; Z needs {volts.min():.1f} to {volts.max():.1f} V")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
