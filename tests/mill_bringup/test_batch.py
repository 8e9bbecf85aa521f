"""The batch loop equals the offline loop, sample by sample (mill_sim.batch)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from mill_common.machine import Friction
from mill_sim.batch import SIGNALS, BatchLoop, perturbed_machine
from mill_sim.metrics import run_metrics
from mill_sim.offline import simulate
from mill_sim.scenario import load_scenario, parse_scenario, scenario_path

RTOL = 1e-12


def offline_signals(scn, plant=None) -> tuple[dict[str, np.ndarray], dict]:
    """The offline run's signals and metrics (`plant`: simulated instead of scn.machine)."""
    log = simulate(scn, plant=plant)
    run = log.to_run_data()
    out = {"true_position": run.true_position, "measured": run.measured,
           "tracking": run.tracking, "contour": run.contour,
           "contour_magnitude": run.contour_magnitude, "effort": run.effort,
           "saturated": run.saturated}
    if run.cc_correction is not None:
        out["cc_correction"] = run.cc_correction
    return out, run_metrics(run, scn.path)


def assert_close(batch: np.ndarray, ref: np.ndarray, what: str) -> None:
    if batch.dtype == bool:
        assert np.array_equal(batch, ref), what
        return
    scale = np.max(np.abs(ref)) or 1.0
    err = np.max(np.abs(batch - ref))
    assert err <= RTOL * scale, f"{what}: max deviation {err:.3g} of scale {scale:.3g}"


def check_sample(run, i: int, ref: dict[str, np.ndarray], metrics: dict) -> None:
    for name, arr in ref.items():
        assert_close(run.signals[name][i], arr, f"sample {i} {name}")
    for group in ("rms_um", "max_um", "saturation_percent"):
        for key, value in metrics[group].items():
            assert run.metrics[group][key][i] == pytest.approx(value, rel=1e-9, abs=1e-12), (
                f"sample {i} {group}.{key}")


@pytest.mark.parametrize("name", ["thesis_hinf_disturbed", "thesis_ccpid"])
def test_copies_of_the_nominal_loop_equal_the_offline_loop(name: str) -> None:
    scn = load_scenario(name)
    ref, metrics = offline_signals(scn)
    run = BatchLoop.from_scenario(scn, n=3).run(keep=SIGNALS if scn.cross_coupled else
                                                [s for s in SIGNALS if s != "cc_correction"])
    assert run.n_ticks == scn.n_ticks and not run.diverged.any()
    if name == "thesis_hinf_disturbed":
        assert run.metrics["saturation_percent"]["z"][0] > 10  # the clamp is exercised
    for i in range(3):
        check_sample(run, i, ref, metrics)


def short_scenario(delay: bool) -> object:
    text = scenario_path("thesis_hinf").read_text()
    text = text.replace("anti_windup: false", "anti_windup: true")
    text += "duration_s: 2.0\n" + ("delay_ticks: 1\n" if delay else "")
    return parse_scenario(text, "short")


def test_varied_plants_equal_offline_runs_of_those_plants() -> None:
    scn = short_scenario(delay=True)
    base = scn.machine
    sticky = replace(base, axes={**base.axes, "y": replace(
        base.axes["y"], friction=Friction(0.05, 0.03))})
    machines = [perturbed_machine(base, gain=1.3, speed={"z": 0.7}),
                perturbed_machine(base, gain={"x": 0.8}, speed=1.2),
                sticky,
                base]
    run = BatchLoop.from_scenario(scn, machines).run(
        keep=[s for s in SIGNALS if s != "cc_correction"])
    results = []
    for i, m in enumerate(machines):
        ref, metrics = offline_signals(replace(scn, machine=m))
        check_sample(run, i, ref, metrics)
        results.append((metrics["rms_um"]["x"], metrics["rms_um"]["y"]))
    assert len(set(results)) == len(results)  # the variations do change the runs


def test_perturbed_machine_scales_roots_and_gain() -> None:
    base = load_scenario("thesis_hinf").machine
    m = perturbed_machine(base, gain={"x": 2.0}, speed={"x": 1.5})
    p0 = np.sort(np.roots(base.axes["x"].den))
    p1 = np.sort(np.roots(m.axes["x"].den))
    np.testing.assert_allclose(p1, 1.5 * p0, rtol=1e-12)
    dc0 = base.axes["x"].num[-1] / base.axes["x"].den[-1]
    dc1 = m.axes["x"].num[-1] / m.axes["x"].den[-1]
    assert dc1 == pytest.approx(2.0 * dc0, rel=1e-12)
    assert m.axes["y"] == base.axes["y"]
    with pytest.raises(ValueError, match="unknown axis"):
        perturbed_machine(base, gain={"w": 1.0})


def test_a_part_program_runs_in_the_batch_as_offline() -> None:
    # a G-code scenario's trajectory is sampled lazily (ProgramTrajectory, no `position`
    # array): the batch once failed on it with an AttributeError
    base = scenario_path("program_default")
    program = "G21 G90 G17\\nG1 X0.5 F120\\nG2 X1.5 Y0 I0.5 J0\\nM30\\n"
    scn = parse_scenario(base.read_text() + f'program:\n  file: batch.ngc\n  text: "{program}"\n',
                         "batch_program", base_dir=base.parent)
    ref, metrics = offline_signals(scn)
    run = BatchLoop.from_scenario(scn, n=2).run(keep=[s for s in SIGNALS if s != "cc_correction"])
    assert run.n_ticks == scn.n_ticks == 2651
    assert metrics["rms_um"]["contour"] > 1.0  # the arc is followed with an error
    for i in range(2):
        check_sample(run, i, ref, metrics)


def test_what_the_batch_does_not_model_is_refused() -> None:
    with pytest.raises(ValueError, match="cutting load is not modelled"):
        BatchLoop.from_scenario(load_scenario("cut_circle_hinf"), n=1)
