"""Commissioning: excite, identify, synthesise, gate and run (behind `millctl commission`).

For each axis: run its shipped identification and verification experiments (`ident_<a>`,
`verify_<a>`), identify it (orders: X 2 poles 1 zero, Y and Z 3 poles 1 zero, as the
source), write the identified machine model, synthesise H-infinity controllers from it with
the source's weights, gate them, and run the inclined-circle benchmark with them on the
(simulated) machine, beside the published controllers. Everything lands in one directory
(default `bags/commission/`), moved into place only when complete.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

from mill_common.console import UserError, finite_or_none, log

__all__ = ["ORDERS", "commission"]

ORDERS = {"x": (2, 1), "y": (3, 1), "z": (3, 1)}  # (poles, zeros) as the source identified


def _scenario_with_controller(name: str, controller_file: Path, out: Path) -> Path:
    """A copy of scenario `name` that runs the H-inf controllers of `controller_file`."""
    from mill_common.config import _Loader, load_yaml
    from mill_sim.scenario import scenario_path

    _, text = load_yaml(scenario_path(name), "scenario")  # the one reader of user files
    doc = yaml.load(text, Loader=_Loader)
    doc["description"] = f"{doc.get('description', name)}; commissioned controllers"
    doc["controller"] = {"type": "hinf", "file": str(controller_file),
                         "discretization": "tustin", "anti_windup": False}
    out.write_text(yaml.safe_dump(doc, sort_keys=False))
    return out


def commission(axes: Sequence[str], mode: str = "offline", weights: str = "thesis_weights",
               scenario: str = "thesis_hinf", out: str | None = None,
               domain_id: int | None = None) -> dict[str, Any]:
    """Commission `axes` into `out` (default bags/commission); return commission.json's doc.

    The document: identification (axis -> ident document), synthesis (axis -> figures),
    model_file, controller_file, scenario_file and runs (commissioned, published).
    """
    from mill_bag.output import staged_output
    from mill_cli.ident import ident_document, identify_bags, write_identified_model
    from mill_cli.runs import run_scenario
    from mill_cli.synth import synthesize_axes
    from mill_common.machine import load_machine_model

    final = Path(out) if out else Path.cwd() / "bags" / "commission"
    if out and final.exists():
        raise UserError(f"output directory exists, refusing to overwrite: {final}")
    with staged_output(final, explicit=out is not None) as work:
        work.mkdir()
        fits: dict[str, Any] = {}
        idents: dict[str, Any] = {}
        for a in axes:
            bags = {}
            for kind in ("ident", "verify"):
                bags[kind] = work / f"{kind}_{a}"
                run_scenario(f"{kind}_{a}", mode, str(bags[kind]), plots=False,
                             domain_id=domain_id)
            n_poles, n_zeros = ORDERS[a]
            log(f"commission: identifying {a} ({n_poles} poles, {n_zeros} zero)")
            fits[a], _ = identify_bags([bags["ident"]], [bags["verify"]], a, n_poles, n_zeros)
            idents[a] = ident_document(fits[a], a)
        model_file = write_identified_model(fits, None, work / "identified_model.yaml",
                                            f"identified axes {''.join(axes)}")
        controllers = work / "controllers.yaml"
        synth = synthesize_axes(load_machine_model(model_file), weights, list("xyz"),
                                controllers)
        scenario_file = _scenario_with_controller(scenario, final / "controllers.yaml",
                                                  work / f"{scenario}_commissioned.yaml")
        # The scenario names the controller file at its final place; run it from here.
        (work / "staging").mkdir()
        staged = _scenario_with_controller(scenario, controllers,
                                           work / "staging" / scenario_file.name)
        ours = run_scenario(str(staged), mode, str(work / "circle_commissioned"),
                            domain_id=domain_id)
        published = run_scenario(scenario, mode, str(work / "circle_published"),
                                 domain_id=domain_id)
        staged.unlink()
        (work / "staging").rmdir()
        ours["scenario"] = f"{scenario} (commissioned)"
        published["scenario"] = f"{scenario} (published)"
        summary = {"identification": idents, "synthesis": synth,
                   "model_file": str(final / model_file.name),
                   "controller_file": str(final / controllers.name),
                   "scenario_file": str(final / scenario_file.name),
                   "runs": [ours, published]}
        (work / "commission.json").write_text(
            json.dumps(finite_or_none(summary), indent=2) + "\n")
    log(f"commission: results in {final}")
    return summary
