"""The floor of a scenario: the smallest contour error a bounded input can reach on its
path under its sinusoidal disturbance (the service behind `millctl floor`).

Any machine model (the scenario's, or `--machine FILE`) and any tones (the scenario's
`disturbance:` sinusoids, or a `--disturbance` file's): `mill_sim.floor.contour_floor`,
in steady state and from rest (the run's start: the machine at rest, the tones at their
phase of tick 0). The other disturbance terms (noise, steps, ramps, cutting) are no tones
and are listed as left out. With a recorded run of the scenario (`--run BAG`), its Ec and
its ratio to the floor from rest.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from mill_common.console import UserError
from mill_common.contract import AXES

__all__ = ["floor_document", "format_floor"]

UM = 1e6
SAME_PATH_M = 1e-9  # a run's setpoints within this of the path's: a run of the path (m)


def floor_document(scenario: str, machine_file: str | None = None,
                   disturbance_file: str | None = None, run_bag: str | None = None
                   ) -> dict[str, Any]:
    """The floor of `scenario` (a shipped name or a file) as a JSON-ready dict: `floor_um`
    (from rest), `floor_steady_um`, per axis the volts cancelling its tones would need and
    its residual RMS in steady state and from rest (um), the tones, the terms left out, and
    with `run_bag` the run's Ec and `ratio_to_floor`."""
    from mill_common.machine import load_machine_model
    from mill_plant.disturbance import parse_disturbance_text
    from mill_sim.floor import contour_floor, path_arrays, tones_of_terms
    from mill_sim.scenario import load_scenario

    scn = load_scenario(scenario)
    plant = load_machine_model(machine_file) if machine_file else scn.machine
    if disturbance_file is not None:
        from mill_cli.commission import disturbance_text

        terms = parse_disturbance_text(disturbance_text(disturbance_file) or "[]")
    else:
        terms = list(scn.disturbances)
    tones = tones_of_terms(terms)
    pos, tan = path_arrays(scn.trajectory, scn.n_ticks)
    floor = contour_floor(plant, pos, tan, scn.rate_hz, tones)
    doc: dict[str, Any] = {
        "scenario": scn.name,
        "machine": str(machine_file) if machine_file else "the scenario's",
        "tones": [{"frequency_rad_s": t.frequency_rad_s,
                   "amplitude_um": {a: t.amplitude_m[i] * UM for i, a in enumerate(AXES)},
                   "phase_deg": math.degrees(t.phase_rad[0])} for t in tones],
        "left_out": sorted({type(t).__name__.lower() for t in terms} - {"sinusoid"}),
        "floor_um": floor.from_rest_um,
        "floor_steady_um": floor.contour_um,
        "axes": {a: {"cancel_v": f.cancel_v, "rms_um": f.rms_um,
                     "from_rest_rms_um": f.from_rest_rms_um, "at_rest_um": f.at_rest_um,
                     "at_extreme_um": f.at_extreme_um} for a, f in floor.axes.items()},
    }
    if run_bag is not None:
        doc["run"] = _run_doc(Path(run_bag), pos, floor.from_rest_um)
    return doc


def _run_doc(bag: Path, path_m: np.ndarray, floor_um: float) -> dict[str, Any]:
    """A recorded run's Ec (um) beside the floor; the run must follow the same path (its
    setpoints the path's to within `SAME_PATH_M`)."""
    from mill_bag.bagio import read_run

    run = read_run(bag)
    c = np.asarray(run.contour_magnitude, float)
    sp = np.asarray(run.setpoint, float)
    if sp.shape != path_m.shape or float(np.max(np.abs(sp - path_m))) > SAME_PATH_M:
        raise UserError(f"--run: {bag} is not a run of this path (its setpoints differ from "
                        "the scenario's)")
    ec = float(np.sqrt(np.mean(c * c))) * UM
    return {"bag": str(bag), "ec_um": ec,
            "ratio_to_floor": ec / floor_um if floor_um > 0 else math.nan}


def format_floor(doc: dict[str, Any]) -> str:
    """The floor document as the lines `millctl floor` prints."""
    tones = "; ".join(
        f"{t['frequency_rad_s']:.4g} rad/s (" + ", ".join(
            f"{a} {v:.3g}" for a, v in t["amplitude_um"].items() if v > 0) + " um)"
        for t in doc["tones"]) or "none"
    lines = [f"floor of {doc['scenario']} (machine: {doc['machine']}); tones: {tones}"]
    if doc["left_out"]:
        lines.append(f"left out (not tones): {', '.join(doc['left_out'])}")
    if not doc["tones"]:
        lines.append("no sinusoid in the disturbance: nothing for the command to afford")
    lines.append("axis  cancel (V)  steady RMS (um)  from rest RMS (um)")
    for a, f in doc["axes"].items():
        lines.append(f"{a:<5} {f['cancel_v']:10.3f}  {f['rms_um']:15.3f}  "
                     f"{f['from_rest_rms_um']:18.3f}")
    lines.append(f"Ec floor: {doc['floor_um']:.3f} um from rest, {doc['floor_steady_um']:.3f} "
                 "um in steady state")
    if "run" in doc:
        r = doc["run"]
        lines.append(f"run {r['bag']}: Ec {r['ec_um']:.3f} um, {r['ratio_to_floor']:.3f} x the "
                     "floor from rest")
    return "\n".join(lines)
