"""Short scenarios for the bringup tests (a fraction of a second of machine time)."""

from __future__ import annotations

import re
import signal
import subprocess
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"


class Docs:
    """The user documentation read as one text (the README, the user guide and the results),
    so a figure is found in whichever section it is printed."""

    files = (README, ROOT / "docs" / "user-guide.md", ROOT / "docs" / "results.md")

    def read_text(self) -> str:
        return "\n\n".join(f.read_text() for f in self.files)


DOCS = Docs()


def benchmark_rows(label: str, name: str = r"\w+") -> dict[str, list[str]]:
    """The results' benchmark table (section "Benchmark against the source"): scenario
    (matching the regex `name`) -> the printed numbers of its row whose second column is
    `label` ("ours", "beyond")."""
    text = DOCS.read_text()
    block = text.split("## Benchmark against the source", 1)[1].split("```")[1]
    rows = {}
    for line in block.splitlines():
        m = re.match(rf"({name})\s+{label}\s+(.*)$", line)
        if m:
            rows[m.group(1)] = m.group(2).split()
    return rows


HINF = """\
controller:
  type: hinf
  file: published_hinf
"""

CCPID = """\
controller:
  type: ccpid
  gain_unit: V/mm
  axes:
    x: {kp: 1.0, ki: 0.01, kd: 0.0005, n: 100}
    y: {kp: 1.5, ki: 0.01, kd: 0.0005, n: 100}
    z: {kp: 1.0, ki: 0.01, kd: 0.0005, n: 100}
  contour: {kp: 0.4, ki: 0.005, kd: 0.0005, n: 100}
gate:
  min_phase_margin_deg: 2.0
"""


def short_scenario(controller: str = HINF, extra: str = "") -> str:
    """A 1 mm inclined circle at 4 mm/s: about 0.9 s, 900 ticks at 1 kHz."""
    return f"""\
description: short test circle
rate_hz: 1000
seed: 3
path:
  type: inclined_circle
  diameter_mm: 1
  inclination_deg: 45
  axis: x
  start_mm: [0, 0, 0]
limits:
  feed_mm_s: 4
  acceleration_mm_s2: 40
  jerk_mm_s3: 800
{controller}{extra}"""


@pytest.fixture
def scenario_file(tmp_path: Path):
    """Write a short scenario YAML into tmp_path and return its path."""

    def make(name: str = "short", controller: str = HINF, extra: str = "") -> Path:
        p = tmp_path / f"{name}.yaml"
        p.write_text(short_scenario(controller, extra))
        return p

    return make


def _emulator() -> str:
    from mill_graph.graph import executable_path

    return str(executable_path("mill_plant", "daq_emulator"))


@pytest.fixture
def daq(tmp_path):
    """A DAQ emulator started by hand (as a user would, with its own model and
    disturbance), on a free loopback port; yields (process, address)."""
    procs: list[subprocess.Popen] = []

    def start(*args: str) -> tuple[subprocess.Popen, str]:
        i = len(procs)
        port_file, log = tmp_path / f"daq{i}.address", tmp_path / f"daq{i}.log"
        with open(log, "wb") as fh:
            procs.append(subprocess.Popen([_emulator(), "--bind", "127.0.0.1:0", "--port-file",
                                           str(port_file), *args], stdout=fh,
                                          stderr=subprocess.STDOUT))
        end = time.monotonic() + 60  # generous: a loaded machine
        while not port_file.is_file():
            assert procs[i].poll() is None and time.monotonic() < end, log.read_text()
            time.sleep(0.02)
        return procs[i], port_file.read_text().strip()

    yield start
    for proc in procs:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        proc.wait(10)
