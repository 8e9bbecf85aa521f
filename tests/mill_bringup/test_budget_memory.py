"""Long programs under a 4 GB address space (`ulimit -v 4000000`, the real millctl): planning
memory follows the program's length, so programs of many moves (the distance to the
programmed path as a moves x ticks array would take 32 GB) or of many turns (a helix as
chords) run there, without MemoryError, and the bag holds every tick."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mill_graph.rosenv import executable_path

from .limits import GB4, run_limited

MILLCTL = str(executable_path("mill_bringup", "millctl"))

COLLINEAR_200K = ("G21 G90 G17 G64\nG1 X0 Y0 Z0 F60\n"
                  + "".join(f"X{i * 0.00001:.5f}\n" for i in range(1, 200_001)) + "M30\n")
HELIX_20_TURNS = "G21 G90 G17\nG1 X0 Y0 Z0 F60\nG2 X0 Y0 Z-0.1 I0.05 J0 P20\nM30\n"


@pytest.mark.parametrize(("name", "text", "ticks"), [
    pytest.param("collinear", COLLINEAR_200K, 42_000, id="200k-collinear-G64-moves"),
    pytest.param("helix", HELIX_20_TURNS, 13_000, id="20-turn-0.1mm-helix")])
def test_a_long_program_runs_in_a_4gb_address_space(tmp_path: Path, name: str, text: str,
                                                    ticks: int) -> None:
    prog = tmp_path / f"{name}.ngc"
    prog.write_text(text)
    r, took = run_limited([MILLCTL, "run", str(prog), "--mode", "offline", "--no-plots",
                           "--out", "out"], tmp_path, GB4, timeout_s=300)
    assert "Traceback" not in r.stderr and "MemoryError" not in r.stderr, r.stderr
    assert r.returncode == 0, r.stderr
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert abs(summary["n_ticks"] - ticks) < 0.05 * ticks, summary["n_ticks"]
    assert took < 300
