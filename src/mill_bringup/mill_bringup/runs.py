"""Running scenarios into bag directories (the service behind `millctl run` and `thesis`)."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from mill_bringup.console import Progress, UserError, finite_or_none, log

__all__ = ["THESIS_SCENARIOS", "MODES", "default_out", "run_scenario", "run_thesis",
           "simulate_offline"]

THESIS_SCENARIOS = ("thesis_ccpid", "thesis_ccpid_disturbed", "thesis_hinf",
                    "thesis_hinf_disturbed")
MODES = ("graph", "composed", "offline")


def default_out(scenario: str) -> Path:
    """bags/<name> in the working directory (name: the shipped name or the file's stem)."""
    name = Path(scenario).stem if scenario.endswith((".yaml", ".yml")) else scenario
    return Path.cwd() / "bags" / name


def run_scenario(scenario: str, mode: str, out: str | None, plots: bool = True,
                 realtime: bool = False, plant: str = "plant_sim",
                 domain_id: int | None = None, discovery: str = "LOCALHOST",
                 backend: str = "sim", namespace: str = "") -> dict[str, Any]:
    """Run one scenario into its bag directory; return its summary (`discovery`: the
    nodes' ROS_AUTOMATIC_DISCOVERY_RANGE)."""
    from mill_bringup.gate_cache import cached_gate_scenario
    from mill_bringup.metrics import run_metrics
    from mill_bringup.output import staged_output
    from mill_bringup.report import plot_run
    from mill_bringup.scenario import load_scenario

    scn = load_scenario(scenario)
    final = Path(out) if out else default_out(scenario)
    if out and final.exists():
        raise UserError(f"output directory exists, refusing to overwrite: {final}")
    if mode == "offline" and (realtime or plant != "plant_sim"):
        raise UserError("--realtime and --plant need --mode graph or composed")
    if backend != "sim" and plant != "axis_driver":
        raise UserError(f"--backend {backend} needs --plant axis_driver")
    if namespace:
        from mill_bringup.rosenv import check_namespace

        check_namespace(namespace)
    gate = cached_gate_scenario(scn)
    for w in gate.warnings:
        log(f"gate warning: {w}")
    log(f"{scn.name}: {scn.n_ticks} ticks at {scn.rate_hz:g} Hz, "
        f"{scn.controller.kind} controller, mode {mode}"
        + (", real time" if realtime else "") + (f", {plant}" if mode != "offline" else ""))
    with staged_output(final, explicit=out is not None) as work:
        t0 = time.perf_counter()
        extra: dict[str, Any] = {}
        if mode == "offline":
            logged = simulate_offline(scn)
            extra["loop_elapsed_s"] = logged.elapsed_s
            extra["ticks_per_s"] = scn.n_ticks / logged.elapsed_s if logged.elapsed_s else None
            t1 = time.perf_counter()
            from mill_bringup.runbag import write_run_bag

            run = logged.to_run_data()
            write_run_bag(work, run, scn.t0_ns)
            extra["bag_write_s"] = time.perf_counter() - t1
        else:
            from mill_bringup.bagio import read_run
            from mill_bringup.graph import run_graph

            extra["plant"] = run_graph(scn, work, mode, realtime, plant, domain_id,
                                       discovery=discovery, backend=backend,
                                       namespace=namespace)
            elapsed = time.perf_counter() - t0
            extra["elapsed_s"] = elapsed
            extra["ticks_per_s"] = scn.n_ticks / elapsed
            run = read_run(work)
        summary = run_metrics(run, scn.path)
        summary.update({
            "scenario": scn.name, "mode": mode, "realtime": realtime, "rate_hz": scn.rate_hz,
            "duration_s": scn.n_ticks / scn.rate_hz, "controller": scn.controller.kind,
            **extra, "gate": gate.summary_dict(),
        })
        (work / "summary.json").write_text(json.dumps(finite_or_none(summary), indent=2) + "\n")
        if plots:
            plot_run(run, summary, work / "plots" / f"{scn.name}.png")
    summary["bag"] = str(final)
    log(f"{scn.name}: bag written to {final}")
    return summary


def run_thesis(mode: str, bags: str | None, plots: bool = True,
               domain_id: int | None = None) -> list[dict[str, Any]]:
    """The four source scenarios into `bags`/<name> (default bags/<name>, replaced)."""
    results = []
    for name in THESIS_SCENARIOS:
        out = str(Path(bags) / name) if bags else None
        if out and Path(out).exists():
            raise UserError(f"output directory exists, refusing to overwrite: {out}")
        results.append(run_scenario(name, mode, out, plots=plots, domain_id=domain_id))
    return results


def simulate_offline(scn: Any) -> Any:
    """The offline loop of `scn` with a progress line on stderr (a TickLog)."""
    from mill_bringup.offline import simulate

    return simulate(scn, Progress(scn.name))
