"""Running scenarios into bag directories (the service behind `millctl run` and `thesis`)."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mill_common.console import Progress, RunFault, UserError, finite_or_none, log, shown
from mill_sim.budget import DEFAULT_MAX_TICKS

if TYPE_CHECKING:
    from mill_sim.scenario import Scenario

__all__ = ["THESIS_SCENARIOS", "BEYOND_SCENARIOS", "MODES", "run_scenario", "run_thesis",
           "run_cuts", "simulate_offline"]

THESIS_SCENARIOS = ("thesis_ccpid", "thesis_ccpid_disturbed", "thesis_hinf",
                    "thesis_hinf_disturbed")
# The rows beyond the source: the same benchmark, nominal and disturbed, with a
# model-inverse feedforward, a CC-PID tuned by a stated rule (with and without the
# cross-coupling), the cross-coupled robust controller and the project's best scheme (and
# its adaptive variant on a disturbance frequency it is not told).
BEYOND_SCENARIOS = ("thesis_hinf_ff", "thesis_hinf_ff_disturbed",
                    "thesis_ccpid_tuned_nocc", "thesis_ccpid_tuned_nocc_disturbed",
                    "thesis_ccpid_tuned", "thesis_ccpid_tuned_disturbed",
                    "thesis_hinf_cc", "thesis_hinf_cc_disturbed",
                    "contour_best", "contour_best_disturbed", "contour_adaptive_disturbed")
MODES = ("graph", "composed", "offline", "manager")


def run_scenario(scenario: str, mode: str, out: str | None, plots: bool = True,
                 realtime: bool = False, plant: str = "plant_sim",
                 domain_id: int | None = None, discovery: str = "LOCALHOST",
                 backend: str = "sim", namespace: str = "",
                 max_ticks: int = DEFAULT_MAX_TICKS,
                 feed_override_percent: float | None = None,
                 allow_long_dwell: bool = False,
                 address: str | None = None, live_port: int | None = None) -> dict[str, Any]:
    """Run one scenario (or a part program PART.ngc, with the `program_default` scenario;
    `feed_override_percent` scales a program's F words, `allow_long_dwell` lets its G4 P
    exceed 60 s; its reader's notes are logged) into its bag directory; return its
    summary (its `faults` and
    `node_exits` say whether it ended by a fault: see `faults`; `discovery`: the nodes'
    ROS_AUTOMATIC_DISCOVERY_RANGE; `address`: with backend `udp`, the DAQ already running
    there, instead of an emulator started for the run; `live_port`: the live node beside the
    run serves it to Foxglove on 127.0.0.1 at that port).

    The output (`bags/<stem>/` or `out`: see `output`) and the arguments are checked first,
    then the scenario (its tick count against `max_ticks`, its bag against the free disk),
    then the gate; only then is anything allocated or started."""
    from mill_bag.output import check_output, default_output
    from mill_sim.budget import bag_bytes, check_disk, check_memory, run_memory_bytes
    from mill_sim.gate_cache import cached_gate_scenario
    from mill_sim.scenario import load_program, load_scenario, scenario_path

    _check_run_args(mode, realtime, plant, backend, namespace, domain_id, address)
    if live_port is not None:
        if mode == "offline":
            raise UserError("--live needs a mode with nodes: graph, composed or manager (an "
                            "offline run has no topics to serve)")
        if not 0 <= live_port <= 65535:
            raise UserError(f"--live: the port must be in 0..65535, got {live_port}")
    explicit = out is not None
    final = check_output(out if out is not None else default_output(scenario), explicit)
    if scenario.endswith(".ngc"):
        scn = load_program(scenario, feed_override_percent, max_ticks=max_ticks,
                           allow_long_dwell=allow_long_dwell)
    else:
        scn = load_scenario(scenario, max_ticks=max_ticks,
                            feed_override_percent=feed_override_percent,
                            allow_long_dwell=allow_long_dwell)
    for n in scn.program.notes if scn.program is not None else ():
        log(f"note: {n}")
    for w in scn.warnings:
        log(f"warning: {w}")
    if backend == "udp" and address is None and _cuts(scn):
        raise UserError("a cutting load is computed from the run's path, which the DAQ "
                        "emulator does not know: run it with --backend sim or plant_sim")
    check_disk(final, bag_bytes(scn.n_ticks, scn.cross_coupled, len(scn.text)))
    check_memory(run_memory_bytes(scn.n_ticks, scn.trajectory.n_ticks, mode), scn.name)
    gate = cached_gate_scenario(scn)
    for w in gate.warnings:
        log(f"gate warning: {w}")
    log(f"{scn.name}: {scn.n_ticks} ticks at {scn.rate_hz:g} Hz, "
        f"{scn.controller.kind} controller, mode {mode}"
        + (", real time" if realtime else "") + (f", {plant}" if mode != "offline" else ""))
    nodes = {"realtime": realtime, "plant": plant, "domain_id": domain_id,
             "discovery": discovery, "backend": backend, "namespace": namespace,
             "address": address, "live_port": live_port}
    try:
        summary = _run_staged(scn, final, explicit, scenario_path(scenario), mode, plots, gate,
                              nodes)
    except RunFault as exc:  # the recorder died: its staged bag is kept for `recover`
        raise RunFault(f"{scn.name}: {exc}", exc.codes,
                       f"; what it recorded is kept: `millctl recover {shown(final)}` "
                       "restores it") from None
    summary["bag"] = str(final)
    log(f"{scn.name}: bag written to {shown(final)}")
    return summary


def _run_staged(scn: Scenario, final: Path, explicit: bool, scenario_file: Path,
                mode: str, plots: bool, gate: Any, nodes: dict[str, Any]) -> dict[str, Any]:
    """The run itself, into a staging directory moved to `final` when complete (see
    `output.staged_output`); its summary. `nodes`: `_run_nodes`'s options."""
    from mill_bag.output import staged_output
    from mill_sim.metrics import run_metrics
    from mill_sim.report import plot_run

    with staged_output(final, explicit, inputs=[scenario_file], log=log) as work:
        if mode == "offline":
            from mill_sim.longrun import run_offline

            # in chunks: the bag, the figures and a thinned copy for the plot, so a long
            # run holds bounded memory (the loop's time includes writing the bag)
            offline = run_offline(scn, work, Progress(scn.name))
            extra: dict[str, Any] = {
                "loop_elapsed_s": offline.elapsed_s,
                "ticks_per_s": scn.n_ticks / offline.elapsed_s if offline.elapsed_s else None}
            run, summary = offline.plot_run, offline.metrics
        else:
            from mill_bag.bagio import read_run

            extra = _run_nodes(scn, work, mode, **nodes)
            run = read_run(work)
            summary = run_metrics(run, scn.path)
        if scn.program is not None:
            from mill_sim.part_metrics import part_metrics

            summary["part"] = part_metrics(run, scn.program, scn.rate_hz, scn.tool_diameter_m)
        summary.update({
            "scenario": scn.name, "mode": mode, "realtime": nodes["realtime"],
            "rate_hz": scn.rate_hz,
            "duration_s": scn.n_ticks / scn.rate_hz, "controller": scn.controller.kind,
            **extra, "gate": gate.summary_dict(),
        })
        (work / "summary.json").write_text(json.dumps(finite_or_none(summary), indent=2) + "\n")
        if plots:
            plot_run(run, summary, work / "plots" / f"{scn.name}.png")
    return summary


def _cuts(scn: Scenario) -> bool:
    """The scenario has a cutting load (a disturbance term at the plant input)."""
    from mill_plant.cutting import Cutting

    return any(isinstance(t, Cutting) for t in scn.disturbances)


def _check_run_args(mode: str, realtime: bool, plant: str, backend: str, namespace: str,
                    domain_id: int | None, address: str | None = None) -> None:
    """The run options that do not go together (UserError: one line), and a DAQ given by
    `address` that does not answer or is held by another driver."""
    if mode not in MODES:
        raise UserError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    if mode == "offline" and (realtime or plant != "plant_sim"):
        raise UserError("--realtime and --plant need --mode graph, composed or manager")
    if backend != "sim" and plant != "axis_driver":
        raise UserError(f"--backend {backend} needs --plant axis_driver")
    if address is not None and backend != "udp":
        raise UserError("--address needs --plant axis_driver --backend udp")
    if namespace:
        from mill_graph.rosenv import check_namespace

        check_namespace(namespace)
    check_domain_id(domain_id)
    if address is not None:
        from mill_graph.daq import check_address

        check_address(address)


def _run_nodes(scn: Scenario, work: Path, mode: str, realtime: bool, plant: str,
               domain_id: int | None, discovery: str, backend: str, namespace: str,
               address: str | None = None, live_port: int | None = None) -> dict[str, Any]:
    """Run the scenario's nodes (graph, composed or manager) into the bag `work`; the
    summary's run entries (plant, node_exits, elapsed_s, ticks_per_s)."""
    from mill_graph.graph import run_graph

    t0 = time.perf_counter()
    plant_summary = run_graph(scn, work, mode, realtime, plant, domain_id, discovery=discovery,
                              backend=backend, namespace=namespace, address=address,
                              live_port=live_port)
    elapsed = time.perf_counter() - t0
    return {"plant": plant_summary, "node_exits": plant_summary.pop("node_exits", []),
            "elapsed_s": elapsed, "ticks_per_s": scn.n_ticks / elapsed}


def run_thesis(mode: str, bags: str | None, plots: bool = True,
               domain_id: int | None = None, beyond: bool = True) -> list[dict[str, Any]]:
    """The four source scenarios, then (`beyond`) the rows beyond the source, into
    `bags`/<name> (default bags/<name>, replaced); every output is checked before the first
    run starts; each result says `beyond_source`."""
    names = THESIS_SCENARIOS + (BEYOND_SCENARIOS if beyond else ())
    results = _run_each("thesis", names, mode, bags, plots=plots, domain_id=domain_id)
    for name, r in zip(names, results):
        r["beyond_source"] = name in BEYOND_SCENARIOS
    return results


def run_cuts(mode: str, bags: str | None, plots: bool = True, domain_id: int | None = None,
             feed_override_percent: float | None = None) -> list[dict[str, Any]]:
    """The four chapter 4 cuts into `bags`/<name> (default bags/<name>, replaced); every
    output is checked before the first run starts; a feed override (percent, LinuxCNC's)
    shortens them for a quick look."""
    from mill_sim.part_table import CUT_SCENARIOS

    return _run_each("cuts", CUT_SCENARIOS, mode, bags, plots=plots, domain_id=domain_id,
                     feed_override_percent=feed_override_percent)


def _run_each(verb: str, names: tuple[str, ...], mode: str, bags: str | None,
              **kw: Any) -> list[dict[str, Any]]:
    """Run each scenario into `bags`/<name> (default bags/<name>), every output checked
    before the first run starts, saying which run of how many."""
    from mill_bag.output import check_output, default_output

    outs = [str(Path(bags) / name) if bags else None for name in names]
    for name, out in zip(names, outs):
        check_output(Path(out) if out else default_output(name), explicit=out is not None)
    results = []
    for i, (name, out) in enumerate(zip(names, outs), 1):
        log(f"{verb}: run {i} of {len(names)}: {name}")
        results.append(run_scenario(name, mode, out, **kw))
    return results


MAX_DOMAIN_ID = 232  # ROS 2 on Linux: 0..232 (port arithmetic of DDS)


def check_domain_id(domain_id: int | None) -> None:
    """Refuse a ROS domain id outside 0..232 before any node starts."""
    if domain_id is not None and not 0 <= domain_id <= MAX_DOMAIN_ID:
        raise UserError(f"--domain-id: must be in 0..{MAX_DOMAIN_ID}, got {domain_id}")


def simulate_offline(scn: Any) -> Any:
    """The offline loop of `scn` with a progress line on stderr (a TickLog)."""
    from mill_sim.offline import simulate

    return simulate(scn, Progress(scn.name))
