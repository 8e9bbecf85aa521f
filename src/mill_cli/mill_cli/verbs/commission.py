"""`millctl commission`: learn a machine from its own experiments, design its controllers,
verify them on it."""

from __future__ import annotations

import argparse
from typing import Any

from mill_common.console import emit_json

ORDER = 80
DESCRIPTION = (
    "Commission a machine from its own experiments (the machine is the only holder of its "
    "model): the disturbance's tones heard, a holding law by step tests, a probe per axis, "
    "multisines on all axes at once on interleaved lines, a verification run and a quiet "
    "hold, each inside a safe box; per axis the model order from the data, poles and zeros "
    "with uncertainties, the 3x3 coupling; H-infinity cores with weights from the identified "
    "plants inside the feedforward and internal models at the measured tones, gated on the "
    "model and on sampled plants; the inclined-circle benchmark on the machine beside the "
    "floor. Exit status 3 when an experiment ends by a safety trip (its bag kept).")


def register(sub: argparse._SubParsersAction) -> None:

    s = sub.add_parser(
        "commission", help="identify a machine from its own experiments, design and verify "
        "its controllers",
        description=DESCRIPTION)
    s.add_argument("--machine", default="machine_default",
                   help="the machine to commission: a machine-model file, simulated "
                        "(default the shipped machine_default); commissioning reads only "
                        "its experiments' data. With --plant axis_driver: the DAQ "
                        "emulator's model, or with --address the drive's configuration "
                        "only (command limits, travel, encoders)")
    s.add_argument("--disturbance", default=None, metavar="YAML",
                   help="the simulated machine's disturbance: a list in the scenario "
                        "`disturbance:` syntax (not told to commissioning)")
    s.add_argument("--plant", default="plant_sim", choices=("plant_sim", "axis_driver"),
                   help="plant_sim: the simulated machine in this process (each experiment "
                        "from rest); axis_driver: the machine behind --backend udp")
    s.add_argument("--backend", default=None, choices=("udp",),
                   help="with --plant axis_driver: udp, a DAQ (the DAQ emulator started "
                        "for the commissioning with --machine and --disturbance, or the "
                        "one at --address)")
    s.add_argument("--address", default=None, metavar="HOST:PORT",
                   help="with --backend udp: commission the DAQ already running there (a "
                        "real machine, or an emulator started by hand)")
    s.add_argument("--prior", default=None, metavar="FILE",
                   help="a machine model used as a prior (the multisines' shaping below the "
                        "probe's band); none by default")
    s.add_argument("--max-machine-time-s", type=float, default=180.0,
                   help="machine-time budget of the experiments and the benchmark "
                        "(default 180 s)")
    s.add_argument("--box-mm", type=float, default=2.0,
                   help="the safe box: every experiment stays within start +- this "
                        "(default 2 mm)")
    s.add_argument("--seed", type=int, default=0,
                   help="the simulated machine's noise seed and the robustness draws' seed")
    s.add_argument("--out", default=None, help="output directory (default bags/commission)")
    s.add_argument("--json", action="store_true", help="print commission.json on stdout")
    s.set_defaults(func=cmd_commission)


def _table(doc: dict[str, Any]) -> str:
    lines = []
    for a, d in doc["identification"].items():
        poles = ", ".join(f"{p[0]:.4g}{p[1]:+.4g}j" if p[1] else f"{p[0]:.4g}"
                          for p in d["poles"])
        lines.append(f"axis {a}: {d['order']['poles']} poles, {d['order']['zeros']} zeros "
                     f"(poles {poles} rad/s); verification fit {d['fit_val_percent']:.2f} % "
                     f"(time), {d['fit_val_freq_percent']:.2f} % (frequency)")
        f = d.get("friction")
        if f and f["taken_out"]:
            lines.append(f"axis {a}: dry friction {1e3 * f['coulomb_v']:.1f} mV sliding, "
                         f"{1e3 * f['static_v']:.1f} mV standing (taken out of the "
                         "identification)")
    for t in doc["disturbance"]["tones"]:
        amp = ", ".join(f"{a} {v:.3g}" for a, v in t["amplitude_um"].items())
        lines.append(f"tone {t['frequency_rad_s']:.3f} rad/s: {amp} um")
    noise = ", ".join(f"{a} {v:.3g}" for a, v in doc["disturbance"]["noise_um"].items())
    lines.append(f"noise: {noise} um RMS")
    for a, d in doc["design"].items():
        lines.append(f"design {a}: crossover {d['crossover_rad_s']:.4g} rad/s, PM "
                     f"{d['phase_margin_deg']:.1f} deg, GM {d['gain_margin_db']:.1f} dB, "
                     f"modulus margin {d['modulus_margin']:.2f}")
    rb = doc["robust"]
    lines.append(f"robust: {rb['samples']} sampled plants per axis, stable fraction "
                 f"{rb['stable_fraction']:.3g}")
    rms = doc["benchmark"]["rms_um"]
    lines.append(f"benchmark: Ex {rms['x']:.3f}, Ey {rms['y']:.3f}, Ez {rms['z']:.3f}, "
                 f"Ec {rms['contour']:.3f} um; floor {doc['floor_um']:.3f} um; ratio "
                 f"{doc['ratio_to_floor']:.3f} (the floor from rest; "
                 f"{doc['floor_steady_um']:.3f} um in steady state)")
    lines.append(f"machine time: {doc['machine_time_s']:.1f} s (wall {doc['wall_time_s']:.1f} "
                 "s, lockstep)")
    return "\n".join(lines)


def cmd_commission(args: argparse.Namespace) -> int:
    from mill_cli.commission import commission
    from mill_cli.commission_plan import plan_for_budget
    from mill_cli.commission_target import RETURN_BUDGET_S, Target, check_target, open_target
    from mill_common.console import UserError, log
    from mill_sim.faults import EXIT_FAULT

    if not args.box_mm > 0:
        raise UserError(f"--box-mm must be > 0, got {args.box_mm:g}")
    if args.seed < 0:
        raise UserError(f"--seed must be >= 0, got {args.seed}")
    target = Target(args.plant, args.backend, args.address, args.machine, args.disturbance,
                    args.seed)
    check_target(target)
    plan = plan_for_budget(args.max_machine_time_s, args.box_mm * 1e-3, args.seed,
                           RETURN_BUDGET_S if target.plant == "axis_driver" else 0.0)
    with open_target(target) as machine:
        doc = commission(machine, plan, args.out, args.prior, target.doc())
    if args.json:
        emit_json(doc)
    elif "fault" not in doc:
        print(_table(doc))
    if "fault" in doc:
        f = doc["fault"]
        for x in f["faults"]:
            log(f"millctl: fault: {f['experiment']}: {x['code']}"
                f"{' ' + x['axis'] if x['axis'] else ''}: {x['detail']}")
        log(f"millctl: commissioning ended by a fault; the bag is kept: {f['bag']}")
        return EXIT_FAULT
    return 0
