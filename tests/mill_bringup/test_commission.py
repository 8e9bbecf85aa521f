"""millctl commission: a machine learned from its own experiments only.

Short plans (`--max-machine-time-s 100`: an 8 s identification period): the shipped machine
under 100 um at 75 rad/s (not told) end to end through the CLI (the JSON contract, poles
within 5 % where the lines excite them, the tone, the benchmark within 1.3 x the floor, the
scenario that replays it); a machine with moved gains and poles commissioned while a
profile hook watches that no function outside the machine's own code receives its model
(and its file is gone before the first experiment); a machine with an added lightly damped
mode identified (the probe finds the mode, the lines gather around it, the order keeps it);
a fault in an experiment: exit status 3 and the bag kept.
"""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from mill_graph.graph import executable_path

MILLCTL = str(executable_path("mill_bringup", "millctl"))
SHORT = ["--max-machine-time-s", "100"]
DIST75 = "- {type: sinusoid, amplitude_um: 100, frequency_rad_s: 75, axes: [x, y, z]}\n"

# (zeros, poles, numerator's leading coefficient in um/V) per axis
SHIPPED = {"x": ([-0.0244], [-0.2173, -0.0095], 5.693e4),
           "y": ([-0.0249], [-0.8181 + 2.7415j, -0.8181 - 2.7415j, -0.0080], 5.48e5),
           "z": ([-15.37], [-0.2798 + 2.0679j, -0.2798 - 2.0679j, -606.91], 3.556e5)}
MOVED = {"x": ([-0.0244], [-0.40, -0.0095], 1.6 * 5.693e4),
         "y": ([-0.0249], [-1.2 + 4j, -1.2 - 4j, -0.008], 0.7 * 5.48e5),
         "z": ([-12.0], [-0.4 + 3j, -0.4 - 3j, -400.0], 1.2 * 3.556e5)}
W_MODE, ZETA_MODE = 300.0, 0.03  # a lightly damped mode added to X
MODE = dict(SHIPPED, x=(SHIPPED["x"][0], SHIPPED["x"][1] + [
    complex(-ZETA_MODE * W_MODE, W_MODE * np.sqrt(1 - ZETA_MODE ** 2)),
    complex(-ZETA_MODE * W_MODE, -W_MODE * np.sqrt(1 - ZETA_MODE ** 2))],
    SHIPPED["x"][2] * W_MODE ** 2))

JSON_KEYS = {"machine_time_s", "identification", "cross_coupling", "disturbance", "design",
             "robust", "benchmark", "floor_um", "ratio_to_floor"}
REPORT_KEYS = {"x", "y", "z", "contour", "true_contour", "measured_contour"}


def machine_text(axes: dict) -> str:
    """A machine-model file of axes given as (zeros, poles, numerator lead) in um/V."""
    lines = ["description: a test machine", "axes:"]
    for a in "xyz":
        zeros, poles, lead = axes[a]
        num = np.real(lead * np.poly(zeros))
        den = np.real(np.poly(poles))
        lines += [f"  {a}:", "    input_unit: V", "    output_unit: um",
                  f"    num: {[float(v) for v in num]}", f"    den: {[float(v) for v in den]}",
                  "    command_limit_v: 10", "    encoder_resolution_nm: 10",
                  f"    travel_min_mm: -{15 if a == 'z' else 25}",
                  f"    travel_max_mm: {15 if a == 'z' else 25}"]
    return "\n".join(lines) + "\n"


def millctl(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([MILLCTL, *args], cwd=cwd, capture_output=True, text=True,
                          timeout=900)


def excited_poles_within(true: dict, ident: dict, tol: float = 0.05) -> list[str]:
    """The true poles inside each axis' excited band (a third of its lowest line to three
    times its highest) that no identified pole matches within `tol`: [] when all do."""
    misses = []
    for a, (_, poles, _) in true.items():
        lo, hi = ident[a]["band_rad_s"]
        got = np.array([complex(*p) for p in ident[a]["poles"]])
        for p in poles:
            if lo / 3 < abs(p) < 3 * hi:
                err = np.min(np.abs(got - p)) / abs(p)
                if err > tol:
                    misses.append(f"{a} {p}: {100 * err:.1f} %")
    return misses


@pytest.fixture(scope="module")
def shipped(tmp_path_factory) -> tuple[Path, dict, subprocess.CompletedProcess]:
    d = tmp_path_factory.mktemp("commission")
    (d / "dist.yaml").write_text(DIST75)
    r = millctl("commission", "--disturbance", "dist.yaml", *SHORT, "--out", "out", "--json",
                cwd=d)
    assert r.returncode == 0, r.stderr
    return d / "out", json.loads(r.stdout), r


def test_shipped_machine_json_contract_and_outputs(shipped):
    out, doc, r = shipped
    assert JSON_KEYS <= set(doc)
    for a in "xyz":
        ax = doc["identification"][a]
        assert {"order", "poles", "zeros", "fit_val_percent"} <= set(ax)
        assert len(ax["poles"]) == ax["order"]["poles"] and ax["fit_val_percent"] > 99.0
        assert set(doc["design"][a]) >= {"phase_margin_deg", "gain_margin_db", "modulus_margin"}
        assert doc["design"][a]["phase_margin_deg"] >= 40
        assert doc["design"][a]["modulus_margin"] >= 0.5
    cc = np.array(doc["cross_coupling"])
    assert cc.shape == (3, 3) and np.allclose(np.diag(cc), 1.0)
    assert np.max(cc - np.eye(3)) < 0.03  # no coupling: the measurement floor (Z's transient)
    assert doc["robust"]["samples"] >= 10 and doc["robust"]["stable_fraction"] == 1.0
    assert set(doc["benchmark"]["rms_um"]) == REPORT_KEYS
    assert doc["machine_time_s"] <= 100
    assert f"machine time: {doc['machine_time_s']:.1f} s" not in r.stdout  # --json: JSON only
    assert "commission: ident (machine time" in r.stderr  # progress through the experiments
    names = sorted(p.name for p in out.iterdir())
    assert names == ["benchmark", "benchmark.yaml", "commission.json", "controllers.yaml",
                     "experiments", "identified_model.yaml", "report", "summary.json"]
    assert sorted(p.name for p in (out / "report").iterdir()) == [
        "1_frequency_response.png", "2_coupling.png", "3_disturbance.png", "4_margins.png",
        "5_benchmark.png"]
    assert all(p.stat().st_size > 10_000 for p in (out / "report").iterdir())
    assert json.loads((out / "summary.json").read_text())["faults"] == []
    from mill_cli.verbs.commission import _table

    table = _table(doc)  # what the verb prints without --json
    rms = doc["benchmark"]["rms_um"]
    assert (f"Ec {rms['contour']:.3f} um; floor {doc['floor_um']:.3f} um; ratio "
            f"{doc['ratio_to_floor']:.3f} (the floor from rest; {doc['floor_steady_um']:.3f} "
            "um in steady state)") in table
    assert f"machine time: {doc['machine_time_s']:.1f} s" in table


def test_shipped_machine_poles_tone_and_benchmark(shipped):
    _, doc, _ = shipped
    assert excited_poles_within(SHIPPED, doc["identification"]) == []
    # Z's lightly damped pair and fast pole are in band, and identified as such
    z = doc["identification"]["z"]
    assert z["order"]["poles"] == 3 and sum(z["in_band_poles"]) == 3
    tones = doc["disturbance"]["tones"]
    assert len(tones) == 1 and tones[0]["frequency_rad_s"] == pytest.approx(75.0, rel=1e-4)
    assert all(v == pytest.approx(100.0, rel=0.02) for v in tones[0]["amplitude_um"].values())
    assert max(doc["disturbance"]["noise_um"].values()) < 0.05  # the 10 nm encoder
    # the identified model's floor: 5.05 um in steady state; from rest, the tone's phase at
    # the benchmark's start adds up to 0.13 um (5.03 at a zero crossing, 5.18 at the peak)
    assert doc["floor_steady_um"] == pytest.approx(5.05, abs=0.1)
    assert doc["floor_steady_um"] - 0.05 <= doc["floor_um"] <= doc["floor_steady_um"] + 0.2
    assert doc["ratio_to_floor"] == pytest.approx(doc["benchmark"]["rms_um"]["contour"]
                                                  / doc["floor_um"])
    assert doc["ratio_to_floor"] <= 1.3


def test_the_benchmark_scenario_replays_on_the_identified_model(shipped, tmp_path):
    out, doc, _ = shipped
    r = millctl("run", str(out / "benchmark.yaml"), "--mode", "offline", "--no-plots",
                "--json", "--out", str(tmp_path / "replay"), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    replay = json.loads(r.stdout)["rms_um"]
    # the measured disturbance on the identified model: near what the machine gave
    assert replay["contour"] == pytest.approx(doc["benchmark"]["rms_um"]["contour"], rel=0.3)


def _profile_watch(model) -> tuple[set[str], object]:
    """A profile hook recording every function outside the machine's own code (its
    __init__ and run and what they call) that receives `model`, its axes or an axis."""
    from mill_sim.machine_runner import BackendMachine, SimulatedMachine

    watched = {id(model), id(model.axes), *(id(v) for v in model.axes.values())}
    own = {f.__code__ for f in (BackendMachine.__init__, BackendMachine.run,
                                SimulatedMachine.__init__)}
    seen: set[str] = set()
    depth = [0]

    def hook(frame, event, arg):
        code = frame.f_code
        if event == "call":
            if code in own:
                depth[0] += 1
            elif depth[0] == 0:
                for v in frame.f_locals.values():
                    if id(v) in watched:
                        seen.add(f"{code.co_filename}:{code.co_name}")
        elif event == "return" and code in own:
            depth[0] -= 1

    return seen, hook


def test_moved_machine_learned_and_designed_without_its_model(tmp_path):
    """The identification and design functions never receive the machine's model: only the
    machine's own code holds it (and its file is deleted before the first experiment:
    nothing reads it again)."""
    from mill_cli.commission import Session, learn
    from mill_cli.commission_design import design_controllers
    from mill_cli.commission_plan import plan_for_budget
    from mill_common.machine import load_machine_model
    from mill_sim.machine_runner import SimulatedMachine

    class Unwatched(SimulatedMachine):
        """The machine, its experiments run without the hook (its own code: the per-tick
        loop would only slow the watch down)."""

        def run(self, experiment, bag, progress=None):
            sys.setprofile(None)
            try:
                return super().run(experiment, bag, progress)
            finally:
                sys.setprofile(hook)

    f = tmp_path / "moved.yaml"
    f.write_text(machine_text(MOVED))
    machine = Unwatched(f, "[{type: sinusoid, amplitude_um: 100, frequency_rad_s: 75}]")
    model = machine._model  # the test's handle on what the machine holds
    assert model.axes["z"].den == tuple(load_machine_model(f).axes["z"].den)
    f.unlink()
    plan = replace(plan_for_budget(100), robust_samples=8)
    (tmp_path / "design").mkdir()
    seen, hook = _profile_watch(model)
    sys.setprofile(hook)
    try:
        got = learn(Session(machine, plan, tmp_path / "bags"), plan)
        design, _ = design_controllers({a: got.idents[a].result for a in "xyz"},
                                       machine.interface, got.dist.tones, got.dist.noise_m,
                                       tmp_path / "design", plan.robust_samples, plan.seed)
    finally:
        sys.setprofile(None)
    assert seen == set()
    from mill_cli.commission import _ident_doc

    assert excited_poles_within(MOVED, {a: _ident_doc(got.idents[a]) for a in "xyz"}) == []
    assert [t.frequency_rad_s for t in got.dist.tones] == [pytest.approx(75.0, rel=1e-4)]
    assert design.stable_fraction == 1.0
    assert all(design.axes[a].figures["phase_margin_deg"] >= 40 for a in "xyz")


def test_lightly_damped_mode_found_and_identified(tmp_path):
    from mill_cli.commission import Session, learn
    from mill_cli.commission_plan import plan_for_budget
    from mill_sim.machine_runner import SimulatedMachine

    f = tmp_path / "mode.yaml"
    f.write_text(machine_text(MODE))
    plan = plan_for_budget(100)
    session = Session(SimulatedMachine(f), plan, tmp_path / "bags")
    got = learn(session, plan)
    res = got.probes["x"].resonances
    assert len(res) == 1 and res[0] == pytest.approx(W_MODE, rel=0.05)
    lines = got.ident_ms["x"].frequencies_rad_s
    assert np.sum(np.abs(lines / W_MODE - 1) < 0.15) >= 8  # every harmonic around it
    x = got.idents["x"]
    # an 8 s period puts X's slow pole (0.22 rad/s) below the band: the mode and a pole
    # for the axis' integrating part are what the band holds; without the mode no
    # candidate comes within the tolerance
    assert x.search.chosen.n_poles >= 3
    best_without = max(c.fit_val_freq_percent for c in x.search.candidates if c.n_poles < 3)
    assert best_without < x.search.best_percent - 5.0
    from mill_cli.commission import _ident_doc

    ident = {a: _ident_doc(got.idents[a]) for a in "xyz"}
    assert excited_poles_within(MODE, ident) == []
    mode = [p for p in x.result.poles if p.imag > 0]
    assert -mode[0].real / abs(mode[0]) == pytest.approx(ZETA_MODE, rel=0.05)
    assert got.dist.tones == []  # no disturbance on this machine
    assert session.machine.elapsed_s <= plan.machine_time_s()


def test_a_prior_shapes_the_lines_below_the_probe():
    """Below the probe's measured lines the holding law's bound stands in (1.5 / kp per
    volt), or, with --prior, the prior model's loop response."""
    from mill_cli.commission_learn import LOOP_PEAK, ProbeResult, _loop_responses

    w = np.array([20.0, 40.0, 80.0])
    probe = ProbeResult(w, 5e-2 / (1j * w), np.full(3, 100.0), ())
    low = np.array([1.0, 5.0])
    t, s = _loop_responses(probe, 30.0, low, None)
    assert np.allclose(t, LOOP_PEAK / 30.0) and np.allclose(s, LOOP_PEAK)
    g = 5e-2 / (1j * low)
    tp, sp = _loop_responses(probe, 30.0, low, lambda x: 5e-2 / (1j * x))
    assert np.allclose(tp, g / (1 + 30.0 * g)) and np.allclose(sp, 1 / (1 + 30.0 * g))
    mid, _ = _loop_responses(probe, 30.0, np.array([30.0]), None)  # between two lines
    assert abs(mid[0]) == pytest.approx(abs(5e-2 / 30j / (1 + 30 * 5e-2 / 30j)), rel=0.01)


def test_shipped_machine_through_the_daq_emulator(tmp_path):
    """`--plant axis_driver --backend udp`: the machine in a DAQ emulator's process, over
    UDP in lockstep, its state kept between experiments (each preceded by a return to its
    start, its bag kept): learned and commissioned to within 1.3 x the floor, the poles
    within 5 % where excited, the wall time stated."""
    (tmp_path / "dist.yaml").write_text(DIST75)
    r = millctl("commission", "--plant", "axis_driver", "--backend", "udp", "--disturbance",
                "dist.yaml", "--max-machine-time-s", "115", "--out", "out", "--json",
                cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["target"]["plant"] == "axis_driver" and doc["target"]["backend"] == "udp"
    assert "DAQ emulator started at 127.0.0.1:" in r.stderr
    names = [e["name"] for e in doc["experiments"]]
    assert "verify_return" in names and names.index("verify_return") + 1 == \
        names.index("verify")
    for e in doc["experiments"]:
        assert Path(e["bag"]).is_dir(), e
    assert sum(e["seconds"] for e in doc["experiments"]) == pytest.approx(
        doc["machine_time_s"], abs=1e-9)
    assert doc["machine_time_s"] <= 115.0 and doc["wall_time_s"] > 0
    assert excited_poles_within(SHIPPED, doc["identification"]) == []
    tone = max(doc["disturbance"]["tones"], key=lambda t: t["amplitude_um"]["x"])
    assert tone["frequency_rad_s"] == pytest.approx(75.0, rel=1e-3)
    assert all(v < 1.0 for v in doc["disturbance"]["noise_um"].values())  # none was added
    assert doc["ratio_to_floor"] <= 1.3


def test_a_fault_ends_commissioning_with_the_bag_kept(tmp_path):
    """A 3 mm jump of the X reading 1 s into the first experiment leaves the 2 mm box."""
    (tmp_path / "jump.yaml").write_text(
        "disturbance:\n  - {type: step, amplitude_um: 3000, time_s: 1, axes: [x]}\n")
    r = millctl("commission", "--disturbance", "jump.yaml", "--out", "out", cwd=tmp_path)
    assert r.returncode == 3, r.stderr
    assert "millctl: fault: listen: TRAVEL_LIMIT x" in r.stderr
    assert r.stdout == ""
    bag = tmp_path / "out" / "experiments" / "listen"
    assert (bag / "listen.mcap").stat().st_size > 0
    faults = json.loads((bag / "summary.json").read_text())["faults"]
    assert [f["code"] for f in faults] == ["TRAVEL_LIMIT"]
    doc = json.loads((tmp_path / "out" / "commission.json").read_text())
    assert doc["fault"]["experiment"] == "listen" and doc["fault"]["bag"] == str(bag)
    assert doc["machine_time_s"] < 1.1
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert [f["code"] for f in summary["faults"]] == ["TRAVEL_LIMIT"]


def test_a_daq_at_an_address_is_commissioned_and_a_fault_there_keeps_the_bag(daq, tmp_path):
    """`--address`: a DAQ emulator started by hand, with its own model and disturbance (a
    3 mm jump of the X reading 1 s in); commissioning drives it over UDP until the listen
    experiment leaves the box: exit status 3, the bag kept, the target in the JSON."""
    _, address = daq("--model", "machine_default", "--rate-hz", "1000", "--disturbance",
                     "[{type: step, amplitude_um: 3000, time_s: 1, axes: [x]}]")
    r = millctl("commission", "--plant", "axis_driver", "--backend", "udp", "--address",
                address, "--out", "out", cwd=tmp_path)
    assert r.returncode == 3, r.stderr
    assert "millctl: fault: listen: TRAVEL_LIMIT x" in r.stderr
    doc = json.loads((tmp_path / "out" / "commission.json").read_text())
    assert doc["target"] == {"plant": "axis_driver", "backend": "udp", "address": address,
                             "machine": "machine_default", "disturbance": None}
    assert doc["fault"]["experiment"] == "listen"
    assert (tmp_path / "out" / "experiments" / "listen" / "listen.mcap").stat().st_size > 0
    assert 0.9 < doc["machine_time_s"] < 1.1


@pytest.mark.parametrize(("args", "message"), [
    (["--machine", "no_such_machine"], "unknown machine model 'no_such_machine'"),
    (["--disturbance", "missing.yaml"], "--disturbance: no such file: missing.yaml"),
    (["--max-machine-time-s", "30"], "commissioning needs at least"),
    (["--box-mm", "0"], "--box-mm must be > 0"),
    (["--backend", "udp"], "--backend and --address need --plant axis_driver"),
    (["--plant", "axis_driver"], "--plant axis_driver takes --backend udp"),
    (["--plant", "axis_driver", "--backend", "udp", "--address", "127.0.0.1"],
     "expected host:port"),
    (["--plant", "axis_driver", "--backend", "udp", "--address", "127.0.0.1:9"],
     "no DAQ answers there"),
])
def test_bad_input_gives_one_line(tmp_path, args, message):
    r = millctl("commission", *args, "--out", "out", cwd=tmp_path)
    assert r.returncode == 2
    assert message in r.stderr.strip().splitlines()[-1] and "Traceback" not in r.stderr
    assert not (tmp_path / "out").exists()


def test_stick_slip_friction_found_and_taken_out(tmp_path):
    """On the stick_slip machine (0.05 V static, 0.03 V Coulomb on every axis) the two
    amplitudes' lines disagree; the friction that reconciles them is found on every axis
    (sliding within 5 %), taken out of the input, and the poles it hid are identified
    (Y's pair at 2.9 rad/s, whose lines get 0.02 V each, below the static level)."""
    from mill_cli.commission import Session, _ident_doc, learn, simulated_machine
    from mill_cli.commission_plan import plan_for_budget
    from mill_sim.machine_cases import get_case, write_case

    model, dist = write_case(get_case("stick_slip"), tmp_path)
    plan = plan_for_budget(100)
    got = learn(Session(simulated_machine(str(model), str(dist)), plan, tmp_path / "bags"),
                plan)
    for a in "xyz":
        f = got.idents[a].friction
        assert f is not None and f.kept, a
        assert f.coulomb_v == pytest.approx(0.03, rel=0.05), a
        assert f.mismatch < 0.1 * f.mismatch_without, a
    ident = {a: _ident_doc(got.idents[a]) for a in "xyz"}
    assert ident["y"]["friction"]["taken_out"] is True
    assert excited_poles_within(SHIPPED, ident) == []
    # the identified model file states the friction (the benchmark's replay has it)
    from mill_cli.commission import _model_friction
    from mill_cli.commission_design import identified_machine
    from mill_common.machine import load_machine_model, write_machine_model

    machine = simulated_machine(str(model), str(dist))
    fric = _model_friction(got.idents, machine.interface)
    models = {a: (got.idents[a].result.num, got.idents[a].result.den) for a in "xyz"}
    out = write_machine_model(identified_machine(models, machine.interface, "id", fric),
                              tmp_path / "identified.yaml", "id")
    back = load_machine_model(out).axes["y"].friction  # the file states um/s
    assert (back.static_v, back.coulomb_v) == (fric["y"].static_v, fric["y"].coulomb_v)
    assert back.stuck_velocity_m_s == pytest.approx(fric["y"].stuck_velocity_m_s, rel=1e-12)
    assert back.stuck_velocity_m_s == pytest.approx(5e-6)  # half a 10 nm count per 1 ms
