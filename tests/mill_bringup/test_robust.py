"""`millctl robust`: Monte Carlo over the plant, its JSON contract and its seed."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from mill_common.machine import load_machine_model
from mill_graph import graph
from mill_sim.metrics import run_metrics
from mill_sim.offline import simulate
from mill_sim.robust import perturb_machine, run_robust
from mill_sim.scenario import load_scenario, scenario_path

MILLCTL = str(graph.executable_path("mill_bringup", "millctl"))


def _short(tmp_path: Path, name: str = "contour_best_disturbed", ticks: int = 300,
           extra: str = "") -> Path:
    src = scenario_path(name)
    text = src.read_text().replace(
        "rate_hz: 1000\n", f"rate_hz: 1000\nduration_s: {ticks / 1000}\n", 1) + extra
    text = text.replace("file: ../parts/", f"file: {src.parent.parent / 'parts'}/")  # programs
    p = tmp_path / f"short_{name}.yaml"
    p.write_text(text)
    return p


def _robust(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([MILLCTL, "robust", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=300)


def test_json_keys_and_reproducibility_with_a_seed(tmp_path):
    scn = str(_short(tmp_path))
    a = _robust(scn, "--samples", "3", "--spread", "0.2", "--seed", "7", "--json", cwd=tmp_path)
    assert a.returncode == 0, a.stderr
    doc = json.loads(a.stdout)  # stdout holds only the JSON document
    assert {"samples", "stable_fraction", "rms_um", "seed"} <= set(doc)
    assert doc["samples"] == 3 and doc["seed"] == 7
    assert 0.0 <= doc["stable_fraction"] <= 1.0
    assert set(doc["rms_um"]) == {"x", "y", "z", "contour"}
    for k, s in doc["rms_um"].items():
        assert set(s) == {"p50", "p95", "max"}
        assert 0 < s["p50"] <= s["p95"] <= s["max"], k
    again = _robust(scn, "--samples", "3", "--spread", "0.2", "--seed", "7", "--json",
                    cwd=tmp_path)
    assert json.loads(again.stdout) == doc
    other = _robust(scn, "--samples", "3", "--spread", "0.2", "--seed", "8", "--json",
                    cwd=tmp_path)
    assert json.loads(other.stdout)["rms_um"] != doc["rms_um"]


def test_zero_spread_gives_the_nominal_run(tmp_path):
    """Spread 0: every sample is the nominal plant, so p50 = max = the offline run's RMS."""
    from mill_sim.metrics import run_metrics
    from mill_sim.offline import simulate
    from mill_sim.scenario import load_scenario

    scn = _short(tmp_path)
    r = _robust(str(scn), "--samples", "2", "--spread", "0", "--json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    s = load_scenario(str(scn))
    m = run_metrics(simulate(s).to_run_data(), s.path)
    assert doc["stable_fraction"] == 1.0
    for k in ("x", "y", "z", "contour"):
        assert doc["rms_um"][k]["p50"] == pytest.approx(m["rms_um"][k], rel=1e-12)
        assert doc["rms_um"][k]["max"] == pytest.approx(m["rms_um"][k], rel=1e-12)


def test_perturbation_scales_gain_and_each_pole_within_the_spread():
    m = load_machine_model()
    rng = np.random.default_rng(3)
    for _ in range(20):
        p = perturb_machine(m, 0.2, rng)
        for a in "xyz":
            p0 = np.sort(np.abs(np.roots(m.axes[a].den)))
            p1 = np.sort(np.abs(np.roots(p.axes[a].den)))
            ratio = p1 / p0  # real factors: |p| scales with them
            assert np.all((ratio > 0.8 - 1e-9) & (ratio < 1.2 + 1e-9))
            g0 = m.axes[a].num[0] / m.axes[a].den[0]
            g1 = p.axes[a].num[0] / p.axes[a].den[0]
            assert 0.8 - 1e-12 <= g1 / g0 <= 1.2 + 1e-12
            assert np.allclose(np.roots(p.axes[a].num), np.roots(m.axes[a].num))


@pytest.mark.parametrize("args,msg", [
    (("--samples", "0", "--spread", "0.2"), "--samples must be in"),
    (("--samples", "2", "--spread", "1.5"), "--spread must be in"),
    (("--samples", "2", "--spread", "0.2", "--seed", "-1"), "--seed must be"),
])
def test_bad_input_is_one_error_line(tmp_path, args, msg):
    r = _robust("contour_best", *args, cwd=tmp_path)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.strip().splitlines()[-1].startswith("millctl: error: ")
    assert msg in r.stderr and "Traceback" not in r.stderr


def test_nominal_cross_coupled_pid_is_stable(tmp_path):
    """The CC-PID's integrators share a pole at z = 1: the stability check uses the merged
    realisation, so the nominal coupled loop is stable (no hidden modes on the circle)."""
    scn = _short(tmp_path, "thesis_ccpid_tuned", ticks=200)
    r = _robust(str(scn), "--samples", "1", "--spread", "0", "--json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["stable_fraction"] == 1.0


def offline_robust(scenario: str, samples: int, spread: float, seed: int) -> dict:
    """`millctl robust`'s document by its route before the batch loop: per sample the gate,
    then the offline loop and `run_metrics` (an independent route to the same floats)."""
    from mill_control.gate import closed_loop_radius
    from mill_control.pid import PidGains, pid_system
    from mill_control.specs import build_cross_coupling
    from mill_sim.scenario_gate import axis_controllers, gate_tangents

    scn = load_scenario(scenario)
    ctrls = axis_controllers(scn)
    contour = getattr(scn.controller, "contour", None)
    rng = np.random.default_rng(seed)
    rms: dict[str, list[float]] = {k: [] for k in "xyz"} | {"contour": []}
    faults: list[dict] = []
    for i in range(samples):
        plant = perturb_machine(scn.machine, spread, rng)
        plants = {a: plant.axes[a].discrete(scn.rate_hz) for a in "xyz"}
        if contour is None:
            radius = closed_loop_radius(plants, ctrls)
        elif isinstance(contour, PidGains):
            radius = closed_loop_radius(plants, ctrls, pid_system(contour, 1 / scn.rate_hz),
                                        gate_tangents(scn))
        else:
            cc = build_cross_coupling(scn.controller, scn.rate_hz, 10.0, scn.machine)
            radius = closed_loop_radius(plants, ctrls, cc.laws, gate_tangents(scn),
                                        reference=True)
        if radius >= 1.0:
            continue
        try:
            with np.errstate(all="ignore"):
                log = simulate(scn, plant=plant)
                m = run_metrics(log.to_run_data(), scn.path)["rms_um"]
        except (ValueError, OverflowError):
            continue
        if log.faults:  # tripped: not stable, its first fault reported
            t_ns, axis, code, detail = log.faults[0]
            faults.append({"sample": i, "code": code, "axis": axis,
                           "time_s": (t_ns - scn.t0_ns) * 1e-9, "detail": detail})
        elif all(np.isfinite(m[k]) for k in rms):
            for k in rms:
                rms[k].append(m[k])
    n = len(rms["x"])
    counts: dict[str, int] = {}
    for f in faults:
        counts[f"{f['code']} {f['axis']}".strip()] = counts.get(
            f"{f['code']} {f['axis']}".strip(), 0) + 1
    return {"scenario": scn.name, "samples": samples, "spread": spread, "seed": seed,
            "stable_fraction": n / samples, "tripped": len(faults),
            "unstable": samples - n - len(faults), "faults": counts, "sample_faults": faults,
            "rms_um": {k: {"p50": float(np.percentile(v, 50)) if v else None,
                           "p95": float(np.percentile(v, 95)) if v else None,
                           "max": float(np.max(v)) if v else None} for k, v in rms.items()}}


@pytest.mark.parametrize("name,extra,spread,seed", [
    ("contour_best_disturbed", "", 0.2, 0),  # internal models, feedforward, reference CC
    ("thesis_hinf_ff", "safety: {following_error_um: 2}\n", 0.2, 0),  # 4 of 6 trip: offline
    ("cut_circle_hinf", "", 0.2, 0),  # the cutting load is not in the batch: offline
    ("thesis_ccpid", "", 0.95, 0),  # a sample not stable
])
def test_robust_on_the_batch_loop_gives_the_offline_loops_floats(tmp_path, name, extra, spread,
                                                                 seed):
    scn = str(_short(tmp_path, name, ticks=600, extra=extra))
    doc = run_robust(scn, 6, spread, seed)
    assert doc == offline_robust(scn, 6, spread, seed)  # every float, exactly
    if name == "thesis_ccpid":
        assert doc["stable_fraction"] == 5 / 6
    if name == "thesis_hinf_ff":  # a tripped sample is not a stable one
        assert (doc["tripped"], doc["stable_fraction"], doc["unstable"]) == (4, 2 / 6, 0)
        assert sum(doc["faults"].values()) == 4
        assert {f["code"] for f in doc["sample_faults"]} == {"FOLLOWING_ERROR"}


def test_every_sample_tripped_is_a_fault_not_a_stable_study(tmp_path):
    """A following-error limit every variation trips (0.01 um): no sample is stable, no RMS
    figure is given, each sample's fault is in the JSON and counted, and millctl exits 3
    with one `millctl: fault:` line (stdout holds only the JSON)."""
    scn = _short(tmp_path, "thesis_hinf_ff", ticks=300,
                 extra="safety: {following_error_um: 0.01}\n")
    r = _robust(str(scn), "--samples", "3", "--spread", "0.2", "--json", cwd=tmp_path)
    assert r.returncode == 3, r.stderr
    assert "Traceback" not in r.stderr
    doc = json.loads(r.stdout)
    assert (doc["stable_fraction"], doc["tripped"], doc["unstable"]) == (0.0, 3, 0)
    assert [f["sample"] for f in doc["sample_faults"]] == [0, 1, 2]
    assert all(f["code"] == "FOLLOWING_ERROR" and f["axis"] in "xyz" and f["time_s"] >= 0
               for f in doc["sample_faults"])
    assert sum(doc["faults"].values()) == 3
    assert all(v is None for s in doc["rms_um"].values() for v in s.values())
    last = r.stderr.rstrip().splitlines()[-1]
    assert last.startswith(f"millctl: fault: robust {doc['scenario']}: every one of the 3 "
                           "samples tripped (FOLLOWING_ERROR"), r.stderr
    assert "0 of 3 samples stable, 3 tripped" in r.stderr
    text = _robust(str(scn), "--samples", "3", "--spread", "0.2", cwd=tmp_path)
    assert text.returncode == 3 and "tripped 3 (FOLLOWING_ERROR" in text.stdout
