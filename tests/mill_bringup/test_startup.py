"""Start-up: what `millctl run --mode offline` and `millctl report` import, and the gate cache.

Each command runs in a fresh interpreter (as a user starts it) that reports which heavy
packages ended up in sys.modules.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from mill_control.hinf import shipped_controller_path
from mill_sim.gate_cache import cache_dir

from .conftest import short_scenario

HEAVY = ("control", "slycot", "matplotlib", "scipy.optimize", "scipy.signal", "scipy",
         "rosbags.typesys.stores.ros2_jazzy", "rosbags")

PROBE = f"""
import json, sys
from mill_cli.cli import main
status = main(sys.argv[1:])
print(json.dumps({{"status": status,
                  "modules": [m for m in {HEAVY!r} if m in sys.modules]}}), file=sys.stderr)
"""


def millctl(*args: str, cwd: Path, cache: Path) -> tuple[int, list[str]]:
    """Run millctl's main in a fresh interpreter; (exit status, heavy modules imported)."""
    env = {**os.environ, "MILL_CACHE_DIR": str(cache)}
    p = subprocess.run([sys.executable, "-c", PROBE, *args], cwd=cwd, env=env,
                       capture_output=True, text=True, timeout=120)
    last = p.stderr.strip().splitlines()[-1]
    probe = json.loads(last)
    assert probe["status"] == 0, p.stderr
    return probe["status"], probe["modules"]


def test_cached_offline_run_and_report_import_no_control(tmp_path) -> None:
    cache = tmp_path / "cache"
    _, cold = millctl("run", "thesis_hinf", "--mode", "offline", "--no-plots", "--out",
                      "cold", cwd=tmp_path, cache=cache)
    assert "scipy.optimize" in cold  # the gate was computed ...
    assert len(list((cache / "gate").glob("*.json"))) == 1  # ... and its verdict stored
    _, warm = millctl("run", "thesis_hinf", "--mode", "offline", "--no-plots", "--out",
                      "warm", cwd=tmp_path, cache=cache)
    assert not {"control", "slycot", "matplotlib", "scipy", "rosbags.typesys.stores.ros2_jazzy"
                } & set(warm), warm  # scipy's ZOH exponentials come from the cache too
    for key in ("gate", "rms_um", "max_um", "saturation_percent"):
        a = json.loads((tmp_path / "cold" / "summary.json").read_text())[key]
        b = json.loads((tmp_path / "warm" / "summary.json").read_text())[key]
        assert a == b, key
    _, rep = millctl("report", "warm", "--json", "--no-plots", cwd=tmp_path, cache=cache)
    assert rep == [], rep  # numpy and the project only


def test_cache_lives_in_the_user_cache_dir(monkeypatch, tmp_path) -> None:
    monkeypatch.delenv("MILL_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert cache_dir() == tmp_path / "mill-motion"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache_dir() == tmp_path / "home" / ".cache" / "mill-motion"


def test_a_changed_controller_file_or_a_bad_entry_is_gated_again(tmp_path) -> None:
    cache = tmp_path / "cache"
    ctrl = tmp_path / "mine.yaml"
    ctrl.write_text(shipped_controller_path("published_hinf").read_text())
    scn = tmp_path / "s.yaml"
    scn.write_text(short_scenario(f"controller:\n  type: hinf\n  file: {ctrl}\n",
                                  "duration_s: 0.05\n"))
    _, first = millctl("run", str(scn), "--mode", "offline", "--no-plots", "--out", "a",
                       cwd=tmp_path, cache=cache)
    _, again = millctl("run", str(scn), "--mode", "offline", "--no-plots", "--out", "b",
                       cwd=tmp_path, cache=cache)
    assert "scipy.optimize" in first and "scipy.optimize" not in again
    ctrl.write_text(ctrl.read_text().replace("gain: 5.2563e5", "gain: 5.2e5"))
    _, changed = millctl("run", str(scn), "--mode", "offline", "--no-plots", "--out", "c",
                         cwd=tmp_path, cache=cache)
    assert "scipy.optimize" in changed
    entries = sorted((cache / "gate").glob("*.json"))
    assert len(entries) == 2
    for e in entries:
        e.write_text("{not json")
    _, broken = millctl("run", str(scn), "--mode", "offline", "--no-plots", "--out", "d",
                        cwd=tmp_path, cache=cache)
    assert "scipy.optimize" in broken
    gates = {d: json.loads((tmp_path / d / "summary.json").read_text())["gate"]
             for d in "abcd"}
    assert gates["a"] == gates["b"] != gates["c"] == gates["d"]
