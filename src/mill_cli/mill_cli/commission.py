"""Commissioning a machine: experiments designed from data, identification, design,
verification (the service behind `millctl commission`).

The target is a `mill_sim.machine_runner.Machine`: `--machine FILE [--disturbance YAML]`
makes a simulated one (a machine-model file and a disturbance list). It is the only holder
of the machine: every step gets what the experiments recorded and the machine's interface
(rate, command limits, travel), never its model; the shipped model (or any) serves as a
prior only when asked (`--prior FILE`: the multisines' shaping below the probe's band).

Steps (each experiment inside the safe box, start +- 2 mm by default, every trip of the
supervisor armed; a fault ends commissioning, its bag kept, exit status 3):
1. listen: the axes held by the ladder's smallest gain: the disturbance's tones;
2. the holding law: step tests raising a P gain per axis (`mill_control.holding`);
3. probe: per axis a short low-amplitude multisine: the plant's gain, band and resonances;
4. identification: multisines on all three axes at once, interleaved lines shaped from the
   probe (the 3x3 response), repetitions averaged; a verification run;
5. quiet hold: the disturbance (tones, noise) and the identification of every axis: the
   order from the data, poles and zeros with uncertainties, dry friction where the two
   amplitudes disagree (`commission_learn`);
6. design: H-infinity cores with weights from the identified plants inside the project's
   laws, gated on the model and on plants from its uncertainty (`commission_design`);
7. verification: the inclined-circle benchmark on the machine, beside the floor of the
   identified model under the measured disturbance, from rest with the tones at their
   phase of the benchmark's start (`mill_sim.floor`).
Everything lands in one directory (default `bags/commission/`), moved into place when
complete: identified_model.yaml, controllers.yaml, benchmark.yaml (`millctl run` replays it
on the identified model), commission.json, summary.json, report/ (PNG pages) and the
experiments' bags (experiments/, benchmark/).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mill_cli.commission_plan import Plan
from mill_common.console import Progress, UserError, finite_or_none, log, root_pairs
from mill_common.contract import AXES
from mill_sim.machine_runner import Experiment, Machine, Record

__all__ = ["CommissionFault", "Session", "Learned", "learn", "commission", "simulated_machine",
           "disturbance_text"]

UM = 1e6
SCENARIO_BYTES = 200_000  # an experiment's scenario text in its bag, at most (the lines)


class CommissionFault(Exception):
    """An experiment ended by a safety trip: commissioning stops there."""

    def __init__(self, record: Record) -> None:
        self.record = record
        codes = ", ".join(f"{f['code']} {f['axis']}".strip() for f in record.faults)
        super().__init__(f"{record.name}: {codes}")


class Session:
    """The machine and the record of what ran on it (names, machine time, bags)."""

    def __init__(self, machine: Machine, plan: Plan, bags: Path) -> None:
        self.machine = machine
        self.plan = plan
        self.bags = bags
        self.records: list[Record] = []
        self.started = time.perf_counter()

    def left_s(self, rungs_done: bool) -> float:
        """Machine time still to come at most (s): the plan minus what ran."""
        if rungs_done:
            steps = sum(1 for r in self.records if r.name.startswith("step_"))
            total = self.plan.machine_time_s(steps)
        else:
            total = self.plan.machine_time_s()
        return max(0.0, total - self.machine.elapsed_s)

    def run(self, experiment: Experiment, bag: Path | None = None) -> Record:
        """Run one experiment into its bag; raise CommissionFault if it tripped."""
        ladder_done = not experiment.name.startswith(("listen", "step_"))
        log(f"commission: {experiment.name} (machine time {self.machine.elapsed_s:.1f} s "
            f"so far, at most {self.left_s(ladder_done):.0f} s to go)")
        bag = bag or self.bags / experiment.name
        bag.parent.mkdir(parents=True, exist_ok=True)
        show = None if experiment.name.startswith(("step_", "listen")) else Progress(
            f"commission: {experiment.name}")
        rec = self.machine.run(experiment, bag, show)
        self.records.append(rec)
        if rec.faults:
            raise CommissionFault(rec)
        return rec


def disturbance_text(disturbance: str | None) -> str | None:
    """The disturbance file's terms as YAML text (a list in the scenario `disturbance:`
    syntax, or a mapping with a `disturbance:` key); None without a file."""
    import yaml

    from mill_common.config import ConfigError, _Loader, load_yaml
    from mill_common.userfile import read_user_text

    if disturbance is None:
        return None
    p = Path(disturbance)
    if not p.is_file():
        raise UserError(f"--disturbance: no such file: {disturbance}")
    # the one reader of user files and the guarded loader (limits, strict numbers)
    raw = yaml.load(read_user_text(p, "disturbance"), Loader=_Loader)
    if isinstance(raw, dict):
        if "disturbance" not in raw:
            raise ConfigError(f"{p}: expected a list of disturbance terms or a "
                              "`disturbance:` key")
        load_yaml(p, "disturbance")  # the strict loader's checks of the file
        raw = raw["disturbance"]
    return yaml.safe_dump(raw if raw is not None else [], default_flow_style=True,
                          width=10_000)


def simulated_machine(model: str, disturbance: str | None, seed: int = 0) -> Machine:
    """The simulated machine of a model file and a disturbance file (see
    `disturbance_text`)."""
    from mill_common.config import ConfigError
    from mill_sim.machine_runner import SimulatedMachine

    text = disturbance_text(disturbance)
    try:
        return SimulatedMachine(model, text, seed=seed)
    except ConfigError as exc:
        where = f"{disturbance}: " if disturbance and "disturbance" in str(exc) else ""
        raise ConfigError(f"{where}{exc}") from None


def _prior(prior: str | None, rate_hz: float) -> dict[str, Any] | None:
    if prior is None:
        return None
    from mill_common.machine import load_machine_model

    model = load_machine_model(prior)
    return {a: model.axes[a].discrete(rate_hz).freqresp for a in AXES}


def _ident_doc(ax: Any) -> dict[str, Any]:
    res, search = ax.result, ax.search
    lo, hi = res.band_rad_s
    return {
        "order": {"poles": len(res.poles), "zeros": len(res.zeros)},
        "poles": root_pairs(res.poles), "zeros": root_pairs(res.zeros),
        "pole_uncertainty": root_pairs(res.pole_uncertainty),
        "zero_uncertainty": root_pairs(res.zero_uncertainty),
        "in_band_poles": [bool(res.in_band(p)) for p in res.poles],
        "in_band_zeros": [bool(res.in_band(z)) for z in res.zeros],
        "fit_val_percent": res.fit_val_percent, "fit_id_percent": res.fit_id_percent,
        "fit_val_freq_percent": res.fit_val_freq_percent,
        "fit_id_freq_percent": res.fit_id_freq_percent,
        "num_um_per_v": [float(c) for c in res.num_um], "den": [float(c) for c in res.den],
        "band_rad_s": [lo, hi], "lines": len(res.w),
        "order_search": [{"poles": c.n_poles, "zeros": c.n_zeros,
                          "fit_val_freq_percent": c.fit_val_freq_percent}
                         for c in search.candidates],
        "friction": _friction_doc(ax.friction),
    }


def _model_friction(idents: Mapping[str, Any], iface: Any) -> dict[str, Any]:
    """The friction taken out of each axis' identification, as the machine model states it
    (standing: below half an encoder count per tick, as it was estimated)."""
    from mill_common.machine import Friction
    from mill_plant.ident_friction import standing_velocity_m_s

    out: dict[str, Any] = {}
    for i, a in enumerate(AXES):
        f = idents[a].friction
        out[a] = (Friction(f.static_v, f.coulomb_v,
                           standing_velocity_m_s(iface.encoder_resolution_m[i], iface.rate_hz))
                  if f is not None and f.kept else None)
    return out


def _friction_doc(f: Any) -> dict[str, Any] | None:
    """The dry friction estimated where the two amplitudes' lines disagreed (None where
    they agreed): the levels (V), the disagreement with and without it, and whether the
    model was identified with it taken out."""
    if f is None:
        return None
    return {"static_v": f.static_v, "coulomb_v": f.coulomb_v, "mismatch": f.mismatch,
            "mismatch_without": f.mismatch_without, "taken_out": f.kept}


def _loops(scn: Any, models: Mapping[str, Any], idents: Mapping[str, Any], n: int,
           seed: int) -> dict[str, Any]:
    """Per axis (nominal loop L(w), a few sampled loops, dt) for the margins page."""
    from mill_common.lti import modal_from_tf
    from mill_control.design_rule import sample_plants
    from mill_control.specs import build_axis_controller

    rng = np.random.default_rng(seed)
    dt = 1.0 / scn.rate_hz
    out = {}
    for a in AXES:
        k = build_axis_controller(scn.controller, a, scn.rate_hz,
                                  scn.machine.axes[a].command_limit_v, scn.machine).discrete  # type: ignore[union-attr]
        num, den = models[a]
        g = modal_from_tf(num, den).discretize(dt, "zoh")
        lo, hi = idents[a].result.band_rad_s
        samples = [modal_from_tf(nm, dn).discretize(dt, "zoh") for nm, dn in sample_plants(
            num, den, [], [], math.sqrt(lo * hi), n, rng)]
        out[a] = ((lambda w, g=g, k=k: g.freqresp(w) * k.freqresp(w)),
                  [(lambda w, s=s, k=k: s.freqresp(w) * k.freqresp(w)) for s in samples], dt)
    return out


def _bag(rec: Record) -> Path:
    """The bag of a record of the session (every one has a bag)."""
    if rec.bag is None:
        raise RuntimeError(f"{rec.name}: ran without a bag")
    return rec.bag


def _experiments_doc(session: Session, root: Path) -> list[dict[str, Any]]:
    """Every experiment and every return to the start before one (on a machine that keeps
    its state), in the order they ran: name, machine time it took and at its start (s),
    bag."""
    returns = [r for r in getattr(session.machine, "returns", [])
               if all(r is not x for x in session.records)]  # a tripped one is in both
    return [{"name": r.name, "seconds": r.seconds, "started_s": r.started_s,
             "bag": str(root / _bag(r).relative_to(session.bags.parent))}
            for r in sorted([*session.records, *returns], key=lambda r: r.started_s)]


def _write(work: Path, doc: dict[str, Any], faults: list[dict[str, Any]]) -> None:
    (work / "commission.json").write_text(json.dumps(finite_or_none(doc), indent=2) + "\n")
    summary = {"kind": "commission", "faults": faults,
               "machine_time_s": doc.get("machine_time_s")}
    (work / "summary.json").write_text(json.dumps(finite_or_none(summary), indent=2) + "\n")


def commission(machine: Machine, plan: Plan, out: str | None = None,
               prior: str | None = None, target: Mapping[str, Any] | None = None
               ) -> dict[str, Any]:
    """Commission `machine` into `out` (default bags/commission); return commission.json's
    document (its `fault` key set when an experiment tripped: its bag is kept)."""
    from mill_bag.output import staged_output
    from mill_sim.budget import bag_bytes, check_disk

    final = Path(out).absolute() if out else Path.cwd() / "bags" / "commission"
    started = time.perf_counter()
    iface = machine.interface
    prior_frf = _prior(prior, iface.rate_hz)
    ticks = int(plan.machine_time_s() * iface.rate_hz)
    experiments = 20  # at most: listen, the ladder's rungs, 3 probes, 3 multisine runs, ...
    check_disk(final, bag_bytes(ticks, False, experiments * SCENARIO_BYTES))
    log(f"commission: at most {plan.machine_time_s():.0f} s of machine time (identification "
        f"period {plan.ident_period_s:g} s, safe box +-{plan.box_m * 1e3:g} mm)")
    with staged_output(final, explicit=out is not None, log=log) as work:
        work.mkdir()
        session = Session(machine, plan, work / "experiments")
        doc: dict[str, Any] = {"target": dict(target or {}), "prior": prior,
                               "plan": _plan_doc(plan)}
        try:
            _steps(session, plan, prior_frf, work, final, doc)
            doc["wall_time_s"] = time.perf_counter() - started
        except CommissionFault as fault:
            rec = fault.record
            doc["machine_time_s"] = machine.elapsed_s
            doc["wall_time_s"] = time.perf_counter() - started
            doc["experiments"] = _experiments_doc(session, final)
            bag = final / _bag(rec).relative_to(work)
            doc["fault"] = {"experiment": rec.name, "bag": str(bag), "faults": rec.faults}
            _write(work, doc, rec.faults)
            log(f"commission: {rec.name} ended by a fault; the bags are kept in {final}")
            return doc
        _write(work, doc, [])
    log(f"commission: results in {final} ({doc['machine_time_s']:.1f} s of machine time)")
    return doc


def _plan_doc(plan: Plan) -> dict[str, Any]:
    return {"box_mm": plan.box_m * 1e3, "listen_s": plan.listen_s,
            "step_window_s": plan.hold.window_s, "probe_period_s": plan.probe_period_s,
            "ident_period_s": plan.ident_period_s,
            "ident_repetitions": plan.ident_repetitions,
            "verify_repetitions": plan.verify_repetitions, "quiet_s": plan.quiet_s,
            "lines_per_axis": plan.lines_per_axis,
            "machine_time_budget_s": plan.machine_time_s()}


@dataclass
class Learned:
    """What the experiments said (see `learn`)."""

    freqs: list[float]
    gains: dict[str, float]
    ladders: dict[str, Any]
    probes: dict[str, Any]
    ident_ms: dict[str, Any]
    verify_ms: dict[str, Any]
    idents: dict[str, Any]
    frf: dict[tuple[str, str], np.ndarray]
    dist: Any


def learn(session: Session, plan: Plan, prior: Any = None) -> Learned:
    """The experiments and what they say: tones, holding law, probe, multisines,
    identification with the 3x3 response, disturbance (commission_learn's steps)."""
    from mill_cli import commission_learn as steps
    from mill_cli.commission_experiments import excitation_experiment, hold_experiment

    iface = session.machine.interface
    run = session.run
    heard = steps.listen(run, plan, iface)
    freqs = [t.frequency_rad_s for t in heard]
    log(f"commission: tones heard: {', '.join(f'{w:.2f}' for w in freqs) or 'none'} rad/s")
    try:
        gains, ladders = steps.holding_law(run, plan, iface, freqs)
    except ValueError as exc:
        raise UserError(f"commission: {exc}") from None
    log("commission: holding law P " + ", ".join(f"{a} {gains[a]:.4g}" for a in AXES) + " V/m")
    probes = steps.probe(run, plan, iface, gains, freqs)
    for a in AXES:
        lo, hi = probes[a].band_rad_s
        log(f"commission: probe {a}: measured {lo:.3g}..{hi:.3g} rad/s, resonances "
            f"{', '.join(f'{w:.3g}' for w in probes[a].resonances) or 'none'} rad/s")
    ident_ms, verify_ms = steps.multisines(plan, iface, probes, gains, freqs, prior)
    fe, box = plan.following_error_m, plan.box_m
    # on a machine that keeps its state: settled longer before the runs the model comes from
    rec_i = run(excitation_experiment("ident", gains, ident_ms, box, fe,
                                      settle_s=plan.ident_settle_s))
    rec_v = run(excitation_experiment("verify", gains, verify_ms, box, fe,
                                      settle_s=plan.ident_settle_s))
    rec_q = run(hold_experiment("quiet", gains, plan.quiet_s, iface.rate_hz, box, fe))
    idents, frf = steps.identify_axes(rec_i, rec_v, ident_ms, verify_ms, freqs, plan,
                                      iface.encoder_resolution_m)
    for a in AXES:
        r = idents[a].result
        log(f"commission: {a}: {len(r.poles)} poles, {len(r.zeros)} zeros, verification fit "
            f"{r.fit_val_percent:.2f} % (time), {r.fit_val_freq_percent:.2f} % (frequency)")
    dist = steps.disturbance(rec_q, {a: (idents[a].result.num, idents[a].result.den)
                                     for a in AXES}, freqs)
    return Learned(freqs, gains, ladders, probes, ident_ms, verify_ms, idents, frf, dist)


def _steps(session: Session, plan: Plan, prior: Any, work: Path, final: Path,
           doc: dict[str, Any]) -> None:
    """The experiments, identification, design and benchmark; fills `doc`."""
    from mill_bag.bagio import read_run
    from mill_cli.commission_design import benchmark_text, design_controllers, without_disturbance
    from mill_cli.commission_report import write_report
    from mill_plant.ident_mimo import coupling_ratios
    from mill_sim.floor import ToneSpec, contour_floor, path_arrays
    from mill_sim.scenario import parse_scenario

    machine = session.machine
    iface = machine.interface
    run = session.run
    try:
        got = learn(session, plan, prior)
    except np.linalg.LinAlgError as exc:  # a fit the data cannot carry: one line, not a trace
        raise UserError(f"commission: identification failed: {exc}") from None
    gains, ladders, probes, idents, frf, dist = (got.gains, got.ladders, got.probes,
                                                 got.idents, got.frf, got.dist)
    ident_ms = got.ident_ms
    try:
        design, models = design_controllers({a: idents[a].result for a in AXES}, iface,
                                            dist.tones, dist.noise_m, work,
                                            plan.robust_samples, plan.seed,
                                            friction=_model_friction(idents, iface))
    except (ValueError, TimeoutError) as exc:  # no design passed; a synthesis over its time
        raise UserError(f"commission: design: {exc}") from None
    final_text = benchmark_text(final / "identified_model.yaml", final / "controllers.yaml",
                                iface.rate_hz, design.fundamental_rad_s, design.harmonics,
                                design.contour, design.feedforward, dist.tones, dist.noise_m,
                                also=design.also)
    (work / "benchmark.yaml").write_text(final_text)
    stage_text = benchmark_text(work / "identified_model.yaml", work / "controllers.yaml",
                                iface.rate_hz, design.fundamental_rad_s, design.harmonics,
                                design.contour, design.feedforward, also=design.also)
    bench = run(Experiment("benchmark", without_disturbance(stage_text),
                           hold_v_per_m=gains),
                work / "benchmark")
    scn = parse_scenario(stage_text, "benchmark")
    tones = [ToneSpec(t.frequency_rad_s, t.amplitude_m, t.phase_rad)  # phases at its start
             for t in dist.tones_at(bench.started_s)]
    floor = contour_floor(scn.machine, *path_arrays(scn.trajectory, scn.n_ticks), scn.rate_hz,
                          tones)
    rms = bench.metrics["rms_um"]
    ratio = rms["contour"] / floor.from_rest_um if floor.from_rest_um > 0 else math.nan
    ratios = coupling_ratios(frf)
    lines = {a: np.asarray(ms.frequencies_rad_s) for a, ms in ident_ms.items()}
    pages = write_report(work / "report", idents, probes, frf, lines, ratios, dist,
                         iface.rate_hz, _loops(scn, models, idents, 12, plan.seed), design,
                         read_run(_bag(bench)), floor.from_rest_um, rms["contour"])
    doc.update({
        "machine_time_s": machine.elapsed_s,
        "experiments": _experiments_doc(session, final),
        "holding_law": {a: {"kp_v_per_m": gains[a], "ladder": [
            {"kp_v_per_m": g, "reached": f.reached, "overshoot": f.overshoot,
             "peak_v": f.peak_v} for g, f in ladders[a].history]} for a in AXES},
        "probe": {a: {"band_rad_s": list(probes[a].band_rad_s),
                      "resonances_rad_s": list(probes[a].resonances),
                      "lines": len(probes[a].w)} for a in AXES},
        "identification": {a: _ident_doc(idents[a]) for a in AXES},
        "cross_coupling": ratios,
        "disturbance": {
            "tones": [{"frequency_rad_s": t.frequency_rad_s,
                       "amplitude_um": {a: t.amplitude_m[i] * UM for i, a in enumerate(AXES)}}
                      for t in dist.tones],
            "noise_um": {a: dist.noise_m[i] * UM for i, a in enumerate(AXES)}},
        "design": {a: _design_doc(design.axes[a]) for a in AXES},
        "internal_model": {"frequency_rad_s": design.fundamental_rad_s,
                           "harmonics": design.harmonics, "contour": design.contour,
                           "further_fundamentals": [{"frequency_rad_s": w, "harmonics": hs}
                                                    for w, hs in design.also]},
        "feedforward": design.feedforward,
        "cross_coupled_gate": design.cross_coupled,
        "robust": {"samples": design.samples, "stable_fraction": design.stable_fraction,
                   "worst": {a: design.axes[a].worst for a in AXES}},
        "benchmark": {"rms_um": rms, "max_um": bench.metrics["max_um"],
                      "saturation_percent": bench.metrics["saturation_percent"],
                      "bag": str(final / "benchmark")},
        "floor_um": floor.from_rest_um,
        "floor_axes_um": {a: floor.axes[a].from_rest_rms_um for a in AXES},
        "floor_steady_um": floor.contour_um,
        "ratio_to_floor": ratio,
        "files": {"identified_model": str(final / "identified_model.yaml"),
                  "controllers": str(final / "controllers.yaml"),
                  "scenario": str(final / "benchmark.yaml"),
                  "report": [str(final / "report" / p.name) for p in pages]},
    })


def _design_doc(ax: Any) -> dict[str, Any]:
    f = ax.figures
    r = ax.synthesis
    return {"phase_margin_deg": f["phase_margin_deg"], "gain_margin_db": f["gain_margin_db"],
            "modulus_margin": f["modulus_margin"], "crossover_rad_s": f["crossover_rad_s"],
            "crossover_target_rad_s": ax.crossover_target_rad_s,
            "crossover_limits_rad_s": ax.limits, "lightly_damped_modes_rad_s": ax.modes_rad_s,
            "crossovers_tried_rad_s": ax.tried, "gamma": r.gamma, "gamma_opt": r.gamma_opt,
            "controller_order": r.controller.order}
