"""The machine `millctl commission` runs its experiments on.

- `--machine FILE [--disturbance YAML]` (`--plant plant_sim`, the default): the simulated
  machine in this process (`mill_sim.machine_runner.SimulatedMachine`), each experiment
  from rest.
- `--plant axis_driver --backend udp --address HOST:PORT`: the DAQ already running there
  (a real machine, or a DAQ emulator started by hand with its own model). `--machine`
  then names the drive's configuration only (command limits, travel, encoder resolution
  of a machine-model file; its transfer functions are not read).
- `--plant axis_driver --backend udp` without `--address`: a DAQ emulator started for the
  commissioning (`mill_graph.daq`) with `--machine`'s model and `--disturbance`, stopped
  after it: the emulator's process holds the machine; commissioning talks to it over UDP
  like to a real one.

Behind the udp backend the machine keeps its state from one experiment to the next, so
every experiment is preceded by a return to its start under the holding law
(`BackendMachine`), and runs in lockstep with the DAQ (each tick's READ and WRITE
exchanged; no deadline: the DAQ's heartbeat watches the link).
"""

from __future__ import annotations

import contextlib
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mill_common.console import GraphError, UserError, log
from mill_sim.machine_runner import Machine

__all__ = ["Target", "check_target", "open_target", "RETURN_BUDGET_S"]

RETURN_BUDGET_S = 1.0  # each experiment's return to its start and settle, in the budget (s)


@dataclass(frozen=True)
class Target:
    """What `commission` was pointed at (commission.json's `target`)."""

    plant: str = "plant_sim"
    backend: str | None = None
    address: str | None = None
    machine: str = "machine_default"
    disturbance: str | None = None
    seed: int = 0

    def doc(self) -> dict[str, Any]:
        return {"plant": self.plant, "backend": self.backend, "address": self.address,
                "machine": self.machine, "disturbance": self.disturbance}


def check_target(t: Target) -> None:
    """One error line for a combination that names no machine."""
    if t.plant == "plant_sim":
        if t.backend is not None or t.address is not None:
            raise UserError("commission: --backend and --address need --plant axis_driver")
        return
    if t.backend != "udp":
        raise UserError("commission: --plant axis_driver takes --backend udp (a DAQ, or the "
                        "DAQ emulator); the simulated machine is --machine without --plant")
    if t.address is not None and t.disturbance is not None:
        raise UserError("commission: --disturbance is the simulated machine's; a DAQ at "
                        "--address has its own")


def _udp_machine(address: str, config_file: str, rate_hz: float) -> Machine:
    from mill_common.machine import load_machine_model
    from mill_plant.backends import Backend
    from mill_plant.node_params import AXIS_DRIVER, backend_kwargs
    from mill_plant.udp_backend import UdpBackend
    from mill_sim.machine_runner import BackendMachine

    kwargs = backend_kwargs({**AXIS_DRIVER.defaults(), "address": address})

    def opened(scn: Any, start_tick: int) -> Backend:
        backend = UdpBackend(**kwargs)
        backend.open()
        return backend

    return BackendMachine(load_machine_model(config_file), opened, rate_hz)


@contextlib.contextmanager
def open_target(t: Target, rate_hz: float = 1000.0) -> Iterator[Machine]:
    """The machine of `t` for the length of the block (a DAQ emulator started for it is
    stopped after it)."""
    from mill_cli.commission import disturbance_text, simulated_machine

    check_target(t)
    if t.plant == "plant_sim":
        yield simulated_machine(t.machine, t.disturbance, t.seed)
        return
    from mill_graph.daq import check_address, start_emulator, stop_emulator
    from mill_plant.node_params import AXIS_DRIVER

    if t.address is not None:
        yield _udp_machine(check_address(t.address), t.machine, rate_hz)
        return
    dist = disturbance_text(t.disturbance) or "[]"
    params = {**AXIS_DRIVER.defaults(), "model": t.machine, "rate_hz": float(rate_hz),
              "seed": int(t.seed), "disturbance": dist, "delay_ticks": 0}
    with tempfile.TemporaryDirectory(prefix="commission-daq-") as tmp:
        try:
            proc, address = start_emulator(params, Path(tmp))
        except GraphError as exc:
            raise UserError(f"commission: {exc}") from None
        log(f"commission: DAQ emulator started at {address} (model {t.machine})")
        try:
            yield _udp_machine(address, t.machine, rate_hz)
        finally:
            stop_emulator(proc)
