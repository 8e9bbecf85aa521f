"""millctl ident and the shipped experiments: JSON contract, accuracy, bad input."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from mill_common.machine import load_machine_model
from mill_graph.graph import executable_path

MILLCTL = str(executable_path("mill_bringup", "millctl"))  # ament index, as ros2 run
KEYS = {"fit_id_percent", "fit_val_percent", "fit_id_freq_percent", "fit_val_freq_percent",
        "num", "den", "poles", "zeros"}


def millctl(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([MILLCTL, *args], cwd=cwd, capture_output=True, text=True,
                          timeout=600)


def experiment(axis: str, kind: str, repetitions: int = 2, rate_hz: int = 200,
               f_max_hz: int = 10, extra: str = "") -> str:
    """A shorter experiment than the shipped ones (200 Hz, 2 repetitions): same design."""
    return f"""\
rate_hz: {rate_hz}
path: {{type: hold}}
{extra}controller:
  type: excitation
  axis: {axis}
  signal:
    kind: {kind}
    f_min_hz: 0.05
    f_max_hz: {f_max_hz}
    lines: 12
    repetitions: {repetitions}
    transient_periods: 1
"""


@pytest.fixture(scope="module")
def x_bags(tmp_path_factory):
    d = tmp_path_factory.mktemp("identx")
    for kind, name in (("identification", "ix"), ("verification", "vx")):
        (d / f"{name}.yaml").write_text(experiment("x", kind))
        r = millctl("run", f"{name}.yaml", "--mode", "offline", "--no-plots", cwd=d)
        assert r.returncode == 0, r.stderr
    return d


def test_ident_json_contract_accuracy_and_model_file(x_bags):
    d = x_bags
    r = millctl("ident", "bags/ix", "--verify", "bags/vx", "--axis", "x", "--poles", "2",
                "--zeros", "1", "--json", "--out", "x_model.yaml", cwd=d)
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert KEYS <= set(doc)
    assert len(doc["den"]) == 3 and doc["den"][0] == pytest.approx(1.0)
    poles = sorted(complex(*p).real for p in doc["poles"])
    # the in-band pole of X (-0.2173 rad/s) within 1 % despite the 10 nm encoder
    assert poles[0] == pytest.approx(-0.2173, rel=0.01)
    assert doc["in_band_poles"][[complex(*p).real for p in doc["poles"]].index(poles[0])]
    assert doc["fit_val_percent"] >= 99.0 and doc["fit_val_freq_percent"] >= 95.0
    # the model file loads and reproduces the DC gain (um/V) of the identified tf
    m = load_machine_model(d / "x_model.yaml")
    assert m.axes["x"].num[-1] / m.axes["x"].den[-1] * 1e6 == pytest.approx(
        doc["num"][-1] / doc["den"][-1], rel=1e-9)
    assert m.axes["y"].den == load_machine_model().axes["y"].den
    assert (d / "x_model_plots" / "ident_x_freq.png").stat().st_size > 10_000


@pytest.mark.parametrize(("args", "message"), [
    (["--axis", "y", "--poles", "2", "--zeros", "1"], "excites axis x, not y"),
    (["--axis", "x", "--poles", "14", "--zeros", "10"], "order too high"),
    (["--axis", "x", "--poles", "1", "--zeros", "2"], "zeros"),
])
def test_bad_input_gives_one_line_and_no_file(x_bags, args, message):
    r = millctl("ident", "bags/ix", *args, "--out", "bad.yaml", cwd=x_bags)
    assert r.returncode == 2
    errors = [line for line in r.stderr.strip().splitlines() if "error" in line]
    assert len(errors) == 1 and message in errors[0], r.stderr
    assert r.stderr.strip().splitlines()[-1] == errors[0]  # progress lines, then the error
    assert not (x_bags / "bad.yaml").exists()


def test_too_few_periods_refused(tmp_path):
    (tmp_path / "short.yaml").write_text(experiment("x", "identification",
                                                    extra="duration_s: 30\n"))
    assert millctl("run", "short.yaml", "--mode", "offline", "--no-plots",
                   cwd=tmp_path).returncode == 0
    r = millctl("ident", "bags/short", "--axis", "x", "--poles", "2", "--zeros", "1",
                "--out", "m.yaml", cwd=tmp_path)
    assert r.returncode == 2 and "too few periods" in r.stderr
    assert not (tmp_path / "m.yaml").exists()


def test_shipped_x_experiment_meets_the_targets(tmp_path):
    """The shipped ident_x / verify_x (1 kHz, 5 repetitions, 10 nm encoder)."""
    for name in ("ident_x", "verify_x"):
        r = millctl("run", name, "--mode", "offline", "--no-plots", cwd=tmp_path)
        assert r.returncode == 0, r.stderr
    r = millctl("ident", "bags/ident_x", "--verify", "bags/verify_x", "--axis", "x",
                "--poles", "2", "--zeros", "1", "--json", "--no-plots", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    fast = min(complex(*p).real for p in doc["poles"])
    assert fast == pytest.approx(-0.2173, rel=0.05)
    assert doc["fit_val_percent"] >= 95.0
    assert np.isfinite(doc["fit_val_freq_percent"])
    # README (examples/ident_effects.py), row 10nm, to its printed precision
    poles = sorted(complex(*p).real for p in doc["poles"])
    assert [f"{v:.5f}" for v in (*poles, complex(*doc["zeros"][0]).real)] == [
        "-0.21733", "-0.00947", "-0.02440"]
    assert [f"{doc[k]:.2f}" for k in ("fit_id_percent", "fit_val_percent",
                                      "fit_id_freq_percent", "fit_val_freq_percent")] == [
        "100.00", "100.00", "99.89", "99.89"]
