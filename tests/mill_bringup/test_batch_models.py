"""The batch loop's model-based laws equal the offline loop's, sample by sample: the
model-inverse feedforward, the plug-in internal models (resonators and integral action,
with their anti-windup under the clamp; the adaptive variant's frequency trackers) and the
internal-model cross-coupling, over varied plants, with the disturbance and the encoder
quantisation (mill_sim.batch)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from mill_sim.batch import SIGNALS, BatchLoop
from mill_sim.batch_banks import pow_half
from mill_sim.offline import simulate
from mill_sim.robust import perturb_machine
from mill_sim.scenario import Scenario, parse_scenario, scenario_path

from .test_batch import check_sample, offline_signals

TICKS = 1500  # 1.5 s: the disturbed Z clamps within it


def short(name: str, *edits: tuple[str, str], extra: str = "") -> Scenario:
    text = scenario_path(name).read_text()
    for old, new in edits:
        assert old in text, old
        text = text.replace(old, new)
    return parse_scenario(text + f"duration_s: {TICKS / 1000}\n" + extra, f"short_{name}")


def plants(scn: Scenario, n: int, seed: int = 4) -> list:
    rng = np.random.default_rng(seed)
    return [scn.machine] + [perturb_machine(scn.machine, 0.2, rng) for _ in range(n - 1)]


MIXED_HARMONICS = ("harmonics: {x: [0, 1], y: [0, 1], z: [0, 1]}",
                   "harmonics: {x: [0, 1], y: [], z: [0]}")
CASES = {
    # H-inf + feedforward + internal models (h = 0, 1) + reference-shift CC, anti-windup
    "best": ("contour_best_disturbed", (), ""),
    # an axis without internal model (plain LTI law), one with integral action only, delay
    "mixed": ("contour_best_disturbed", (MIXED_HARMONICS,), "delay_ticks: 1\n"),
    # the published loops + feedforward, no anti-windup
    "hinf_ff": ("thesis_hinf_ff_disturbed", (), ""),
    # the adaptive internal model (frequency trackers retuning the resonators), one axis
    # without it
    "adaptive": ("contour_adaptive_disturbed", (("harmonics: {x: [0, 1], y: [0, 1], z: [0, 1]}",
                                                 "harmonics: {x: [0, 1], y: [], z: [0, 1]}"),),
                 ""),
    # two fundamentals (75 and 130 rad/s, a tone at each), the resonators' anti-windup auto
    "two_fundamentals": ("contour_best_disturbed", (
        ("    frequency_rad_s: 75      # the spindle", "    frequency_rad_s: [75, 130] #"),
        ("saturation_gradient: 30\n", "saturation_gradient: 30\n    harmonic_anti_windup: auto\n"),
        ("disturbance:\n", "disturbance:\n  - {type: sinusoid, amplitude_um: 30, "
         "frequency_rad_s: 130, axes: [x, y, z]}\n")), ""),
    # PID + feedforward + CC-PID (the correction and the feedforward added to the command)
    "ccpid_ff": ("thesis_ccpid_tuned_disturbed", (("controller:\n", "controller:\n  "
                                                   "feedforward: {type: model_inverse}\n"),),
                 ""),
}


@pytest.mark.parametrize("case", list(CASES))
def test_varied_plants_with_nominal_designs_equal_offline_runs(case: str) -> None:
    """As `millctl robust` runs them: the laws designed on the nominal model, each plant
    varied (offline: `simulate(scn, plant=m)`)."""
    name, edits, extra = CASES[case]
    scn = short(name, *edits, extra=extra)
    machines = plants(scn, 4)
    run = BatchLoop.from_scenario(scn, machines, design=scn.machine).run(keep=SIGNALS)
    assert not run.tripped.any()
    assert run.metrics["saturation_percent"]["z"].max() > 5  # the clamp is exercised
    rms = set()
    for i, m in enumerate(machines):
        ref, metrics = offline_signals(scn, plant=m)
        check_sample(run, i, ref, metrics)
        for key, arr in ref.items():  # in practice bit for bit
            assert np.array_equal(run.signals[key][i], arr), (i, key)
        rms.add(metrics["rms_um"]["contour"])
    assert len(rms) == len(machines)  # the variations do change the runs


def test_laws_designed_on_each_plant_equal_offline_runs_of_those_plants() -> None:
    """`design=None`: each sample's feedforward and internal models on its own machine."""
    scn = short("contour_best_disturbed")
    machines = plants(scn, 3, seed=9)
    run = BatchLoop.from_scenario(scn, machines).run(keep=SIGNALS)
    for i, m in enumerate(machines):
        check_sample(run, i, *offline_signals(replace(scn, machine=m)))


def test_samples_the_supervisor_would_trip_are_flagged() -> None:
    """A following-error limit that some varied plants exceed: the offline run trips and
    holds, so the batch flags those samples (robust reruns them offline); the others equal
    their offline runs."""
    scn = short("thesis_hinf_ff", extra="safety: {following_error_um: 0.2}\n")
    machines = plants(scn, 5)
    run = BatchLoop.from_scenario(scn, machines, design=scn.machine).run(keep=SIGNALS)
    tripped = [bool(simulate(scn, plant=m).faults) for m in machines]
    assert run.tripped.tolist() == tripped
    assert 0 < sum(tripped) < len(machines)
    for i, m in enumerate(machines):
        if not tripped[i]:
            check_sample(run, i, *offline_signals(scn, plant=m))


def test_pow_half_has_the_bits_of_python_pow() -> None:
    """|contour error| is (x*x + y*y + z*z) ** 0.5 in the cores: libm's pow, which differs
    from the correctly rounded sqrt (and from numpy's SIMD power) in some elements."""
    rng = np.random.default_rng(2)
    x = np.abs(rng.standard_normal(300_000)) * 10.0 ** rng.integers(-30, 3, 300_000)
    x[:8] = [0.0, 1.0, 4.0, 0.25, 2.0 ** -1074, np.inf, 1e300, 2.0]
    ref = np.array([v ** 0.5 for v in x.tolist()])
    assert np.count_nonzero(np.sqrt(x) != ref) > 10  # the case exists
    got = pow_half(x.reshape(600, 500)).reshape(-1)
    assert np.array_equal(got, ref)
