"""The machine experiments run on (mill_sim.machine_runner.SimulatedMachine)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mill_common.config import ConfigError
from mill_sim.machine_runner import BackendMachine, Experiment, SimulatedMachine
from mill_sim.offline import simulate
from mill_sim.scenario import parse_scenario

DIST = "[{type: sinusoid, amplitude_um: 50, frequency_rad_s: 40, axes: [x, y, z]}]"
HOLD = """\
rate_hz: 1000
path: {type: hold}
duration_s: 0.5
controller:
  type: pid
  gain_unit: V/m
  axes: {x: {kp: 30, ki: 0, kd: 0}, y: {kp: 10, ki: 0, kd: 0}, z: {kp: 300, ki: 0, kd: 0}}
"""
EXCITE = """\
rate_hz: 1000
path: {type: hold}
safety: {following_error_mm: 5}
controller:
  type: excitation
  hold: {gain_unit: V/m, x: {kp: 30, kd: 0}, y: {kp: 10, kd: 0}, z: {kp: 300, kd: 0}}
  signals:
    period_ticks: 1000
    repetitions: 1
    x: {harmonics: [1], amplitudes_v: [0.2], phases_rad: [0]}
"""


def test_an_experiment_is_the_offline_loop_of_its_scenario():
    machine = SimulatedMachine("machine_default", DIST)
    rec = machine.run(Experiment("hold", HOLD), None)
    scn = parse_scenario(HOLD + f"disturbance: {DIST}\n", "hold")
    run = simulate(scn).to_run_data()
    assert np.array_equal(rec.measured, run.measured) and np.array_equal(rec.effort, run.effort)
    assert rec.seconds == 0.5 and machine.elapsed_s == 0.5 and rec.faults == []


def test_a_machine_behind_any_backend():
    """BackendMachine over a backend its factory makes per experiment (a SimBackend here, a
    UdpBackend for a DAQ): the offline loop's run, the backend closed after it."""
    from mill_common.machine import load_machine_model
    from mill_plant.backends import SimBackend
    from mill_plant.sim import MachineSim

    made = []

    def backend(scn, start_tick):
        b = SimBackend(MachineSim(load_machine_model(), scn.rate_hz, parse_scenario(
            HOLD + f"disturbance: {DIST}\n", "hold").disturbance_table()))
        b.open()
        made.append((b, start_tick))
        return b

    machine = BackendMachine(load_machine_model(), backend)
    rec = machine.run(Experiment("hold", HOLD), None)
    run = simulate(parse_scenario(HOLD + f"disturbance: {DIST}\n", "hold")).to_run_data()
    assert np.array_equal(rec.measured, run.measured) and np.array_equal(rec.effort, run.effort)
    machine.run(Experiment("again", HOLD), None)
    assert [k for _, k in made] == [0, 500] and not any(b.is_open for b, _ in made)


def test_the_disturbance_runs_on_the_machine_clock(tmp_path):
    from mill_bag.bagio import read_run

    machine = SimulatedMachine("machine_default", DIST)
    machine.run(Experiment("first", HOLD), None)
    machine.run(Experiment("second", HOLD), tmp_path / "second")
    scn = parse_scenario(HOLD.replace("0.5", "1.0") + f"disturbance: {DIST}\n", "both")
    both = scn.disturbance_table().array
    assert np.array_equal(read_run(tmp_path / "second").disturbance, both[500:])


def test_the_safe_box_trips_first_and_the_bag_is_kept(tmp_path):
    machine = SimulatedMachine("machine_default")
    rec = machine.run(Experiment("push", EXCITE, box_m=0.2e-3), tmp_path / "push")
    assert [f["code"] for f in rec.faults] == ["TRAVEL_LIMIT"] and rec.faults[0]["axis"] == "x"
    assert "above travel max 0.2000 mm" in rec.faults[0]["detail"]
    assert rec.n_ticks < 1000  # ended at the fault's tick
    assert machine.elapsed_s == rec.seconds
    summary = json.loads((tmp_path / "push" / "summary.json").read_text())
    assert summary["faults"][0]["code"] == "TRAVEL_LIMIT" and summary["box_mm"] == 0.2
    assert (tmp_path / "push" / "push.mcap").stat().st_size > 0
    free = SimulatedMachine("machine_default").run(Experiment("push", EXCITE), None)
    assert free.faults == [] and np.max(np.abs(free.measured[:, 0])) > 0.2e-3


@pytest.mark.parametrize(("text", "message"), [
    (HOLD + f"disturbance: {DIST}\n", "an experiment states no disturbance"),
    (HOLD.replace("rate_hz: 1000", "rate_hz: 500"), "rate_hz must be the machine's 1000 Hz"),
])
def test_an_experiment_states_no_machine_property(text, message):
    with pytest.raises(ConfigError, match=message):
        SimulatedMachine("machine_default").run(Experiment("bad", text), None)
