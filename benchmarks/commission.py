"""The full commissioning run against its goal: the shipped machine, not told its model nor
its disturbance (100 um at 75 rad/s on every axis), commissioned within 3 minutes of
machine time to an Ec within 1.3 x the floor.

Runs `millctl commission`'s service (`mill_cli.commission.commission`, the default plan for
the machine-time budget) on a simulated machine, then, as the harness that knows the
machine, prints beside what commissioning found: the true poles and the relative error of
each identified one inside the excited band, the true tone, and the floor of the true
machine for the same path and disturbance (`mill_sim.floor`, from rest: the tones at their
phase of the benchmark's start) beside the one commissioning computed from its identified
model, and the commissioned loops' margins on the true plant
of each axis (the controllers as the benchmark scenario builds them). Exit status 1 when
the goal is missed (with --case: also identified poles off by more than 5 % inside the
band, or a loop on the true plant below PM 40 deg or modulus margin 0.5). An Ec more than
1 % below the true floor is reported (the floor's steady part is the uncoupled problem's,
above what the axes together reach where two of them keep a residual).

    .venv/bin/python benchmarks/commission.py [--case NAME | --machine FILE]
        [--disturbance YAML] [--udp]
        [--max-machine-time-s 180] [--box-mm 2] [--out DIR] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from mill_cli.commission import commission
from mill_cli.commission_plan import plan_for_budget
from mill_cli.commission_target import RETURN_BUDGET_S, Target, open_target
from mill_common.console import UserError, finite_or_none
from mill_common.machine import load_machine_model
from mill_plant.disturbance import parse_disturbance_text
from mill_sim.floor import Floor, contour_floor, path_arrays, tones_of_terms
from mill_sim.machine_cases import case_names, get_case, write_case
from mill_sim.scenario import parse_scenario

DIST75 = "- {type: sinusoid, amplitude_um: 100, frequency_rad_s: 75, axes: [x, y, z]}\n"
GOAL_RATIO = 1.3
GOAL_MACHINE_S = 180.0
MIN_PHASE_MARGIN_DEG = 40.0  # the margins the goal holds on the true plant
MIN_MODULUS_MARGIN = 0.5
POLE_GOAL_REL = 0.05  # identified poles within 5 % where excited
FLOOR_SLACK = 0.01  # an Ec this far below the true floor is reported as below it


def true_floor(machine_file: str, disturbance_text: str, benchmark: Path,
               started_s: float) -> Floor:
    """The floor of the true machine on the benchmark's path under its sinusoids, their
    phases at the benchmark's start (machine time `started_s`, s: the machine's disturbance
    runs on its clock)."""
    import yaml

    plant = load_machine_model(machine_file)
    terms = parse_disturbance_text(json.dumps(yaml.safe_load(disturbance_text)))
    tones = tones_of_terms(terms, started_s)
    scn = parse_scenario(benchmark.read_text(), "benchmark")
    return contour_floor(plant, *path_arrays(scn.trajectory, scn.n_ticks), scn.rate_hz, tones)


def pole_errors(machine_file: str, ident: dict[str, Any]
                ) -> tuple[dict[str, list[str]], dict[str, list[float]]]:
    """Per axis each true pole: its value and, inside the excited band, the relative error
    of the nearest identified pole; and those relative errors."""
    model = load_machine_model(machine_file)
    out, rel = {}, {}
    for a in "xyz":
        lo, hi = ident[a]["band_rad_s"]
        got = np.array([complex(*p) for p in ident[a]["poles"]])
        rows, errs = [], []
        for p in np.roots(model.axes[a].den):
            if lo / 3 < abs(p) < 3 * hi:
                err = float(np.min(np.abs(got - p)) / abs(p))
                rows.append(f"{p:.5g}: {100 * err:.2f} %")
                errs.append(err)
            else:
                rows.append(f"{p:.5g}: outside the band")
        out[a], rel[a] = rows, errs
    return out, rel


def true_margins(machine_file: str, scenario: Path) -> dict[str, dict[str, float]]:
    """Per axis the commissioned loop K (1 + R) (built as the benchmark scenario builds it:
    its internal models designed on the identified model) on the TRUE plant: closed-loop
    pole radius, phase margin (deg), gain margin (dB), modulus margin, crossover (rad/s)."""
    from mill_control.gate import GateThresholds, check_axis
    from mill_control.specs import build_axis_controller

    plant = load_machine_model(machine_file)
    scn = parse_scenario(scenario.read_text(), "benchmark")
    out = {}
    for a in "xyz":
        ctrl = build_axis_controller(scn.controller, a, scn.rate_hz,
                                     scn.machine.axes[a].command_limit_v, scn.machine)
        rep = check_axis(plant.axes[a].discrete(scn.rate_hz), ctrl.discrete,  # type: ignore[union-attr]
                         GateThresholds(min_modulus_margin=MIN_MODULUS_MARGIN,
                                        min_phase_margin_deg=MIN_PHASE_MARGIN_DEG), axis=a)
        f = rep.axes[a]
        out[a] = {"pole_radius": f.pole_radius, "phase_margin_deg": f.phase_margin_deg,
                  "gain_margin_db": f.gain_margin_db, "modulus_margin": f.modulus_margin,
                  "crossover_rad_s": f.crossover_rad_s, "ok": rep.ok}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default=None, choices=case_names(),
                    help="a machine of mill_sim.machine_cases (its model and disturbance; "
                         "its goal instead of 1.3 x the floor)")
    ap.add_argument("--machine", default="machine_default")
    ap.add_argument("--udp", action="store_true",
                    help="through the DAQ emulator (--plant axis_driver --backend udp): the "
                         "machine in its own process, its state kept between experiments")
    ap.add_argument("--disturbance", default=None, help="a YAML list (default 100 um at "
                    "75 rad/s on every axis)")
    ap.add_argument("--max-machine-time-s", type=float, default=GOAL_MACHINE_S)
    ap.add_argument("--box-mm", type=float, default=2.0,
                    help="the safe box of every experiment: start +- this (mm)")
    ap.add_argument("--out", default=None, help="output directory (default a temporary one)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="commission-"))
    dist = Path(args.disturbance) if args.disturbance else tmp / "dist.yaml"
    case = get_case(args.case) if args.case else None
    if case is not None:
        model_file, dist = write_case(case, tmp)
        args.machine = str(model_file)
    elif not args.disturbance:
        dist.write_text(DIST75)
    out = Path(args.out) if args.out else tmp / "out"
    t0 = time.perf_counter()
    target = Target("axis_driver" if args.udp else "plant_sim", "udp" if args.udp else None,
                    None, args.machine, str(dist))
    plan = plan_for_budget(args.max_machine_time_s, args.box_mm * 1e-3,
                           return_s=RETURN_BUDGET_S if args.udp else 0.0)
    try:
        with open_target(target) as machine:
            doc = commission(machine, plan, str(out), None, target.doc())
    except UserError as exc:
        print(f"commissioning stopped: {exc}", file=sys.stderr)
        return 1
    wall = time.perf_counter() - t0
    if "fault" in doc:
        print(f"commissioning ended by a fault: {doc['fault']}", file=sys.stderr)
        return 1
    started = next(e["started_s"] for e in doc["experiments"] if e["name"] == "benchmark")
    true = true_floor(args.machine, dist.read_text(), out / "benchmark.yaml", started)
    floor_true = true.from_rest_um
    ec = doc["benchmark"]["rms_um"]["contour"]
    poles, rel = pole_errors(args.machine, doc["identification"])
    result = {
        "machine_time_s": doc["machine_time_s"], "wall_s": wall,
        "poles": poles, "pole_rel_errors": rel,
        "orders": {a: doc["identification"][a]["order"] for a in "xyz"},
        "tones": doc["disturbance"]["tones"], "rms_um": doc["benchmark"]["rms_um"],
        "floor_um": doc["floor_um"], "floor_true_um": floor_true,
        "floor_true_steady_um": true.contour_um,
        "ratio_to_floor": doc["ratio_to_floor"],
        "ratio_to_true_floor": ec / floor_true if floor_true > 0 else math.nan,
        "design": {a: {k: doc["design"][a][k] for k in ("crossover_rad_s", "phase_margin_deg",
                                                        "modulus_margin")} for a in "xyz"},
        "true_margins": true_margins(args.machine, out / "benchmark.yaml"),
        "out": str(out),
    }
    goal_um = case.goal_um(floor_true) if case else GOAL_RATIO * floor_true
    result["goal_um"] = goal_um
    margins_ok = all(m["ok"] for m in result["true_margins"].values())
    poles_ok = all(e <= POLE_GOAL_REL for es in result["pole_rel_errors"].values() for e in es)
    # the floor's steady part is the uncoupled problem's: where two axes keep a residual it
    # is above what the axes together reach, and an Ec can come out below it
    result["below_floor"] = bool(ec < floor_true * (1.0 - FLOOR_SLACK))
    ok = (doc["machine_time_s"] <= GOAL_MACHINE_S
          and (floor_true == 0 and case is None or ec <= goal_um)
          and (case is None or margins_ok and poles_ok))
    result["margins_met"], result["poles_met"] = margins_ok, poles_ok
    if args.json:
        print(json.dumps(finite_or_none(result), indent=2))
    else:
        for a in "xyz":
            o = result["orders"][a]
            print(f"axis {a}: {o['poles']} poles, {o['zeros']} zeros; true poles "
                  + "; ".join(result["poles"][a]))
        for t in result["tones"]:
            print(f"tone {t['frequency_rad_s']:.4f} rad/s: " + ", ".join(
                f"{a} {v:.2f}" for a, v in t["amplitude_um"].items()) + " um")
        for a, d in result["design"].items():
            t = result["true_margins"][a]
            print(f"design {a}: crossover {d['crossover_rad_s']:.0f} rad/s, PM "
                  f"{d['phase_margin_deg']:.1f} deg, modulus margin {d['modulus_margin']:.2f}; "
                  f"on the true plant: crossover {t['crossover_rad_s']:.0f} rad/s, PM "
                  f"{t['phase_margin_deg']:.1f} deg, modulus margin {t['modulus_margin']:.2f}, "
                  f"pole radius {t['pole_radius']:.9f}")
        rms = result["rms_um"]
        print(f"benchmark: Ex {rms['x']:.2f}, Ey {rms['y']:.2f}, Ez {rms['z']:.2f}, "
              f"Ec {ec:.2f} um")
        print(f"floor from rest: {doc['floor_um']:.2f} um (identified model), "
              f"{floor_true:.2f} um (true machine; {true.contour_um:.2f} um in steady "
              f"state); Ec / floor {doc['ratio_to_floor']:.3f} / "
              f"{result['ratio_to_true_floor']:.3f}")
        if result["below_floor"]:
            print(f"Ec {ec:.2f} um is below the true machine's floor {floor_true:.2f} um: "
                  "the uncoupled floor is not a bound here")
        print(f"machine time {doc['machine_time_s']:.1f} s, wall {wall:.0f} s; goal (Ec <= "
              f"{goal_um:.2f} um, machine time <= {GOAL_MACHINE_S:.0f} s"
              + (f", poles within {100 * POLE_GOAL_REL:g} % "
                 f"({'yes' if poles_ok else 'no'}), margins on the true plant ("
                 f"{'yes' if margins_ok else 'no'})" if case else "") + "): "
              f"{'met' if ok else 'MISSED'}; results in {out}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
