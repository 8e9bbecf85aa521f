"""The DAQ emulator process of a run whose driver uses the `udp` backend.

`millctl run ... --plant axis_driver --backend udp` starts `daq_emulator` (mill_plant) with
the plant's simulation parameters (model, rate, seed, disturbance, delay: no run length) and
the
driver's heartbeat period and timeout on a free UDP port of the loopback, hands its address
to `axis_driver`, and stops it after the run (a failed run prints its last log lines).
"""

from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path
from typing import Any

from mill_common.console import GraphError
from mill_graph.rosenv import executable_path
from mill_plant.node_params import AXIS_DRIVER

__all__ = ["emulator_args", "start_emulator", "stop_emulator"]


def emulator_args(plant_params: dict[str, Any], bind: str = "127.0.0.1:0") -> list[str]:
    """The emulator's command-line options for the driver parameters of a run's plan: the
    plant simulation's, and the heartbeat of the driver's (its own defaults if unset), so
    the emulator drops the session after as long without the driver's heartbeat as the
    driver allows the emulator's."""
    p = {**AXIS_DRIVER.defaults(), **plant_params}
    return ["--bind", bind, "--model", str(p["model"]), "--rate-hz", repr(float(p["rate_hz"])),
            "--seed", str(int(p["seed"])), "--disturbance", str(p["disturbance"]),
            "--delay-ticks", str(int(p["delay_ticks"])),
            "--heartbeat-period-s", repr(float(p["heartbeat_period_s"])),
            "--heartbeat-timeout-s", repr(float(p["heartbeat_timeout_s"]))]


def start_emulator(plant_params: dict[str, Any], workdir: Path,
                   timeout_s: float = 60.0) -> tuple[subprocess.Popen, str]:
    """Start the emulator (log: <workdir>/daq_emulator.log); return it and its address
    (`timeout_s`: a generous bound; its start took 20 s once on a machine at load 20)."""
    exe = executable_path("mill_plant", "daq_emulator")
    port_file = workdir / "daq_emulator.address"
    with open(workdir / "daq_emulator.log", "wb") as log:
        proc = subprocess.Popen([str(exe), *emulator_args(plant_params), "--port-file",
                                 str(port_file)], stdout=log, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL)
    end = time.monotonic() + timeout_s
    while not port_file.is_file():
        if proc.poll() is not None or time.monotonic() > end:
            stop_emulator(proc)
            tail = (workdir / "daq_emulator.log").read_text(errors="replace").strip()
            raise GraphError(f"the DAQ emulator did not start: {tail[-300:]}")
        time.sleep(0.02)
    return proc, port_file.read_text().strip()


def stop_emulator(proc: subprocess.Popen, timeout_s: float = 5.0) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
