"""`millctl commission`: excite, identify, synthesise, gate and run, in one command.

For each axis: run its shipped identification and verification experiments (`ident_<a>`,
`verify_<a>`), identify it (orders: X 2 poles 1 zero, Y and Z 3 poles 1 zero, as the
source), write the identified machine model, synthesise H-infinity controllers from it with
the source's weights, gate them, and run the inclined-circle benchmark with them on the
(simulated) machine, beside the published controllers. Everything lands in one directory
(default `bags/commission/`), moved into place only when complete.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import yaml

__all__ = ["add_commission_parser", "ORDERS"]

ORDERS = {"x": (2, 1), "y": (3, 1), "z": (3, 1)}  # (poles, zeros) as the source identified


def add_commission_parser(sub: argparse._SubParsersAction) -> None:
    s = sub.add_parser(
        "commission", help="identify the axes, synthesise controllers, run the benchmark",
        description=__doc__.split("\n\n")[1].replace("\n", " "))
    s.add_argument("--axes", default="xyz", help="axes to identify (default xyz)")
    s.add_argument("--mode", default="offline", choices=("offline", "graph", "composed"),
                   help="how the experiments and the benchmark run (default offline)")
    s.add_argument("--weights", default="thesis_weights", help="weights for the synthesis")
    s.add_argument("--scenario", default="thesis_hinf",
                   help="benchmark scenario run with both controller sets")
    s.add_argument("--out", default=None, help="output directory (default bags/commission)")
    s.add_argument("--domain-id", type=int, default=None)
    s.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    s.set_defaults(func=cmd_commission)


def _scenario_with_controller(name: str, controller_file: Path, out: Path) -> Path:
    """A copy of scenario `name` that runs the H-inf controllers of `controller_file`."""
    from mill_bringup.scenario import scenario_path

    doc = yaml.safe_load(scenario_path(name).read_text())
    doc["description"] = f"{doc.get('description', name)}; commissioned controllers"
    doc["controller"] = {"type": "hinf", "file": str(controller_file),
                         "discretization": "tustin", "anti_windup": False}
    out.write_text(yaml.safe_dump(doc, sort_keys=False))
    return out


def cmd_commission(args: argparse.Namespace) -> int:
    from mill_bringup.cli import UserError, emit, log, run_scenario
    from mill_bringup.ident_cli import ident_document, identify_bags
    from mill_bringup.output import staged_output
    from mill_bringup.report import finite_or_none
    from mill_bringup.synth_cli import synthesize_axes
    from mill_plant.model import MachineModel, load_machine_model, write_machine_model

    axes = list(dict.fromkeys(args.axes))
    if not axes or any(a not in "xyz" for a in axes):
        raise UserError(f"--axes: expected letters from xyz, got {args.axes!r}")
    final = Path(args.out) if args.out else Path.cwd() / "bags" / "commission"
    if args.out and final.exists():
        raise UserError(f"output directory exists, refusing to overwrite: {final}")
    with staged_output(final, explicit=args.out is not None) as work:
        work.mkdir()
        base = load_machine_model()
        model_axes = dict(base.axes)
        idents: dict[str, Any] = {}
        for a in axes:
            bags = {}
            for kind in ("ident", "verify"):
                bags[kind] = work / f"{kind}_{a}"
                run_scenario(f"{kind}_{a}", args.mode, str(bags[kind]), plots=False,
                             domain_id=args.domain_id)
            n_poles, n_zeros = ORDERS[a]
            log(f"commission: identifying {a} ({n_poles} poles, {n_zeros} zero)")
            res, _ = identify_bags([bags["ident"]], [bags["verify"]], a, n_poles, n_zeros)
            idents[a] = ident_document(res, a)
            model_axes[a] = replace(model_axes[a], num=tuple(float(c) for c in res.num),
                                    den=tuple(float(c) for c in res.den))
        model_file = work / "identified_model.yaml"
        identified = MachineModel(f"identified axes {''.join(axes)}", model_axes,
                                  str(model_file))
        write_machine_model(identified, model_file, identified.description)
        identified = load_machine_model(model_file)
        controllers = work / "controllers.yaml"
        synth = synthesize_axes(identified, args.weights, list("xyz"), controllers)
        scenario = _scenario_with_controller(args.scenario, final / "controllers.yaml",
                                             work / f"{args.scenario}_commissioned.yaml")
        # The scenario names the controller file at its final place; run it from here.
        (work / "staging").mkdir()
        staged = _scenario_with_controller(args.scenario, controllers,
                                           work / "staging" / scenario.name)
        ours = run_scenario(str(staged), args.mode, str(work / "circle_commissioned"),
                            domain_id=args.domain_id)
        published = run_scenario(args.scenario, args.mode, str(work / "circle_published"),
                                 domain_id=args.domain_id)
        staged.unlink()
        (work / "staging").rmdir()
        ours["scenario"] = f"{args.scenario} (commissioned)"
        published["scenario"] = f"{args.scenario} (published)"
        summary = {"identification": idents, "synthesis": synth,
                   "model_file": str(final / model_file.name),
                   "controller_file": str(final / controllers.name),
                   "scenario_file": str(final / scenario.name),
                   "runs": [ours, published]}
        (work / "commission.json").write_text(
            json.dumps(finite_or_none(summary), indent=2) + "\n")
    log(f"commission: results in {final}")
    if args.json:
        print(json.dumps(finite_or_none(summary), indent=2))
    else:
        for a, d in idents.items():
            print(f"axis {a}: fit id {d['fit_id_percent']:.2f} % / val "
                  f"{d['fit_val_percent']:.2f} % (time), id {d['fit_id_freq_percent']:.2f} % /"
                  f" val {d['fit_val_freq_percent']:.2f} % (frequency)")
        emit([ours, published], False)
    return 0
