"""How real-machine effects change the identified X model (the source's chapter 2 setting).

Runs the shipped X experiments (`ident_x`, `verify_x`: 1 kHz, 20 s period, 5 repetitions)
offline on variants of the simulated machine and identifies X (2 poles, 1 zero) from each:
an ideal encoder, the default 10 nm encoder, plus measurement noise, plus drift, plus
stick-slip friction. Prints the pole/zero errors against the true model and the eq. 2.2 fits
(time and frequency domain, identification and verification data), beside the source's.

    .venv/bin/python examples/ident_effects.py [--variants ideal,10nm,noise,drift,friction]
"""

from __future__ import annotations

import os

# One BLAS thread unless the environment sets a count (before numpy loads OpenBLAS): the
# printed figures then do not depend on the machine's core count (CONTRIBUTING.md:
# "Golden figures").
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from mill_common.machine import Friction, MachineModel, load_machine_model, write_machine_model
from mill_plant.identification import identify
from mill_sim.offline import simulate
from mill_sim.scenario import parse_scenario, scenario_path

TRUE = {"fast pole": -0.2173, "slow pole": -0.0095, "zero": -0.0244}  # rad/s (thesis)
VARIANTS = {
    "ideal": dict(resolution_m=0.0),
    "10nm": dict(),
    "noise": dict(disturbance="[{type: noise, rms_nm: 50, bandwidth_hz: 100, axes: [x]}]"),
    "drift": dict(disturbance="[{type: ramp, rate_um_s: 1, axes: [x]}]"),
    "friction": dict(friction=Friction(static_v=0.05, coulomb_v=0.03)),
}


def run(kind: str, model_file: Path, disturbance: str | None, seed: int):
    text = scenario_path(f"{kind}_x").read_text()
    text = text.replace("machine: machine_default", f"machine: {model_file}")
    text = text.replace("seed: 0", f"seed: {seed}")
    if disturbance:
        text += f"disturbance: {disturbance}\n"
    scn = parse_scenario(text, f"{kind}_x")
    log = simulate(scn)
    u = np.array([c[0][0] for c in log.commands])
    y = np.array([m[0] for m in log.measured])
    return scn.controller.signal, u, y


def identify_variant(name: str, base: MachineModel, tmp: Path):
    """Simulate the X experiments on variant `name` of `base` and identify X (2 poles,
    1 zero): (estimates in rad/s, IdentResult). The model file is written into `tmp`."""
    v = VARIANTS[name]
    ax = base.axes["x"]
    ax = replace(ax, encoder_resolution_m=v.get("resolution_m", ax.encoder_resolution_m),
                 friction=v.get("friction"))
    model = MachineModel(name, {**base.axes, "x": ax}, "")
    path = write_machine_model(model, tmp / f"{name}.yaml", name)
    print(f"{name}: simulating ident_x and verify_x", file=sys.stderr, flush=True)
    ms, u, y = run("ident", path, v.get("disturbance"), 1)
    vms, vu, vy = run("verify", path, v.get("disturbance"), 2)
    print(f"{name}: identifying", file=sys.stderr, flush=True)
    r = identify(u, y, ms.rate_hz, ms.period_ticks, ms.repetitions,
                 ms.transient_periods, ms.harmonics, 2, 1, verify=(vu, vy))
    poles = sorted(r.poles.real)
    return {"fast pole": poles[0], "slow pole": poles[1], "zero": r.zeros.real[0]}, r


def format_row(name: str, est: dict[str, float], r) -> str:
    """One row of the printed table (the README quotes it)."""
    cells = [f"{est[k]:9.5f} ({100 * (est[k] / TRUE[k] - 1):+5.1f}%)" for k in TRUE]
    return (f"{name:<10} {cells[0]:>16} {cells[1]:>16} {cells[2]:>16} "
            f"{r.fit_id_percent:8.2f} {r.fit_val_percent:8.2f} "
            f"{r.fit_id_freq_percent:8.2f} {r.fit_val_freq_percent:8.2f}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--variants", default=",".join(VARIANTS))
    args = ap.parse_args()
    base = load_machine_model()
    with tempfile.TemporaryDirectory() as tmp:
        rows = [format_row(name, *identify_variant(name, base, Path(tmp)))
                for name in args.variants.split(",")]
    print("X identified from the shipped experiments (2 poles, 1 zero); errors vs the true "
          "model, fits by eq. 2.2 in %")
    print(f"{'variant':<10} {'fast pole':>16} {'slow pole':>16} {'zero':>16} "
          f"{'time id':>8} {'time val':>8} {'freq id':>8} {'freq val':>8}")
    for row in rows:
        print(row)
    print(f"{'source':<10} {'':>16} {'':>16} {'':>16} {71.92:8.2f} {68.23:8.2f} "
          f"{86.34:8.2f} {84.2:8.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
