"""The DAQ emulator process of a run whose machine side uses the `udp` backend.

`millctl run ... --plant axis_driver --backend udp` (without `--address`) starts
`daq_emulator` (mill_plant) with the plant's simulation parameters (model, rate, seed,
disturbance, delay; it needs no run length) and the driver's heartbeat period and timeout on
a free UDP port of the loopback, hands its address to `axis_driver` (or the manager), and
stops it after the run (a failed run prints its last log lines). In real time it runs
SCHED_FIFO when permitted, as the loop does: it stands in for the DAQ's own hardware.
`check_address` checks a DAQ given by address (`--address`) before a run.
"""

from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path
from typing import Any

from mill_common.console import GraphError, UserError
from mill_graph import rtsched
from mill_graph.rosenv import executable_path
from mill_plant.node_params import AXIS_DRIVER

__all__ = ["check_address", "emulator_args", "start_emulator", "stop_emulator"]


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
                   timeout_s: float = 60.0, priority: int = 0) -> tuple[subprocess.Popen, str]:
    """Start the emulator (log: <workdir>/daq_emulator.log; `priority`: SCHED_FIFO when
    permitted, 0 = normal); return it and its address (`timeout_s`: a generous bound; its
    start took 20 s once on a machine at load 20)."""
    exe = executable_path("mill_plant", "daq_emulator")
    port_file = workdir / "daq_emulator.address"
    with open(workdir / "daq_emulator.log", "wb") as log, \
            rtsched.priority_of_this_thread(priority):  # the process inherits it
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


def check_address(address: str, timeout_s: float = 1.0) -> str:
    """The DAQ at `address` (host:port), asked for its status before a run: UserError (one
    line) for an address that does not parse or resolve, a DAQ that does not answer within
    `timeout_s`, or one whose session another driver holds; returns the address."""
    from mill_plant.daq_emulator import parse_address
    from mill_plant.udp_backend import query_status

    try:
        host, port = parse_address(address, default_port=-1)
    except ValueError as exc:
        raise UserError(f"--address: {exc}") from None
    if port <= 0:
        raise UserError(f"--address: {address!r} needs a port, host:port (1..65535)")
    try:
        state, age = query_status(address, timeout_s)
    except (OSError, ValueError) as exc:  # TimeoutError is an OSError; ValueError: not MDAQ
        why = (f"no STATUS reply within {timeout_s:g} s" if isinstance(exc, TimeoutError)
               else getattr(exc, "strerror", None) or str(exc))
        raise UserError(f"--address {address}: no DAQ answers there ({why})") from None
    if age >= 0:
        raise UserError(f"--address {address}: the DAQ's session is held by another driver "
                        f"(its last heartbeat {age:.3f} s ago)")
    return address
