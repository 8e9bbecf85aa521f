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
disturbance 120 times: each point of the path sees a periodic steady state). The
computation is `mill_sim.floor.contour_floor`, the general floor (any machine model, any
tones) that `millctl floor` prints for any scenario and `millctl commission` reports beside
its benchmark; this script is its shipped case.

    .venv/bin/python examples/disturbance_floor.py [--samples 200] [--spread 0.2] [--seed 0]

prints the nominal figures and, over the plant variations `millctl robust` samples (the
same seed, the same draws), the p95 of the floor and the range of the volts Z needs.
"""

from __future__ import annotations

import os

# One BLAS thread unless the environment sets a count (before numpy loads OpenBLAS): the
# printed figures then do not depend on the machine's core count (CONTRIBUTING.md:
# "Golden figures").
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
from dataclasses import dataclass

import numpy as np

from mill_common.machine import MachineModel
from mill_plant.disturbance import Sinusoid
from mill_sim import floor as general
from mill_sim.floor import path_input_v, periodic_pulses
from mill_sim.robust import perturb_machine
from mill_sim.scenario import Scenario, load_scenario

__all__ = ["SCENARIO", "PERIOD_STEPS", "Floor", "z_sinusoid", "periodic_pulses",
           "periodic_optimum_m", "path_input_v", "plant_floor", "robust_floors", "main"]

SCENARIO = "contour_best_disturbed"
PERIOD_STEPS = 84  # held input steps per disturbance period (83.8 ms: about 1 ms each)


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


def periodic_optimum_m(pulses: np.ndarray, amplitude_m: float, bias_v: float,
                       limit_v: float) -> float:
    """RMS of y + d (m) over one period for the best input in [-limit, limit] around
    `bias_v`, d a sinusoid of `amplitude_m` sampled at the pulses' steps."""
    steps = len(pulses)
    d = amplitude_m * np.sin(2.0 * np.pi * np.arange(steps) / steps)
    return general.periodic_optimum_m(pulses, d, bias_v, limit_v)


def plant_floor(scn: Scenario, plant: MachineModel) -> Floor:
    """The floor of `plant` on the scenario's path and Z disturbance (mill_sim.floor's
    general floor, with the scenario's sinusoid as the one tone)."""
    pos, tan = general.path_arrays(scn.trajectory, scn.n_ticks)
    f = general.contour_floor(plant, pos, tan, scn.rate_hz,
                              general.tones_of_terms([z_sinusoid(scn)]),
                              from_rest=False)  # the steady floor: what this script prints
    z = f.axes["z"]
    return Floor(z.at_rest_um, z.at_extreme_um, z.extreme_bias_v, z.rms_um, f.contour_um,
                 z.cancel_v)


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
