"""Parameter schemas of the machine-side nodes (`plant_sim`, `axis_driver`).

ROS-free: the nodes declare exactly these (`mill_ros.params.declare`), the graph runner
checks the params file it writes against them, and the scenario loader takes the defaults
of its `safety:` section from them (`mill_plant.safety_config`).
"""

from __future__ import annotations

from mill_common.contract import DEFAULT_T0_NS
from mill_common.paramschema import Param, Schema
from mill_plant.backends import BACKENDS
from mill_plant.daq_protocol import HANDSHAKE_TIMEOUT_S, HEARTBEAT_PERIOD_S, HEARTBEAT_TIMEOUT_S

__all__ = ["PLANT", "BACKEND", "DRIVER", "AXIS_DRIVER", "backend_kwargs"]

PLANT = Schema(
    Param("model", str, "machine_default", "machine model file"),
    Param("following_error_m", float, 0.0, "per-axis following-error limit; 0 = off", "m",
          min=0.0),
    Param("rate_hz", float, 1000.0, "control (sampling) rate", "Hz", positive=True),
    Param("t0_ns", int, DEFAULT_T0_NS, "stamp of tick 0", "ns", min=1),
    Param("n_ticks", int, 0, "ticks to sample, then stop (0 = until stopped)", min=0),
    Param("seed", int, 0, "seed of the noise disturbances", min=0),
    Param("disturbance", str, "[]", "disturbance terms as YAML (scenario `disturbance:` syntax)"),
    Param("delay_ticks", int, 0, "extra command delay (0 or 1 tick)", min=0, max=1),
    Param("realtime", bool, False, "sample on a wall timer instead of lockstep"),
    Param("cross_coupled", bool, False, "the graph has a cross-coupling controller (graph "
          "check)"),
    Param("expect_recorder", bool, False, "wait for the recorder before the first sample"),
    Param("scenario_text", str, "", "scenario YAML to publish on /mill/scenario (and the "
          "path of a cutting load)"),
    Param("watchdog_ticks", int, 20, "real time: consecutive missed command ticks that trip "
          "(>= 1)", min=1),
    Param("lockstep_timeout_s", float, 5.0, "lockstep: a command missing this long trips", "s",
          positive=True),
    Param("stats_file", str, "", "write run figures (JSON) here at shutdown"),
    Param("graph_endpoints", str, "", "{topic: [publishers, subscriptions]} (YAML) discovered "
          "before tick 0; empty = the standard graph"),
    Param("ready_nodes", str, "", "the nodes whose readiness report (mill/ready) tick 0 waits "
          "for, space-separated names (relative: in the plant's namespace); empty = as many "
          "reports as graph_endpoints has mill/ready publishers, from any node"),
)

# The backend of a machine side (axis_driver's, the manager's)
BACKEND = Schema(
    Param("backend", str, "sim", "hardware backend", choices=tuple(sorted(BACKENDS))),
    Param("address", str, "127.0.0.1:47800", "udp backend: the DAQ's address, host:port"),
    Param("udp_timeout_s", float, 0.2, "udp backend: reply timeout of one per-tick exchange "
          "(READ, WRITE)", "s", positive=True),
    Param("udp_handshake_timeout_s", float, HANDSHAKE_TIMEOUT_S, "udp backend: reply timeout "
          "of one try of the bring-up handshake (configure's OPEN and safe state, activate's "
          "ENABLE and RELEASE); at least udp_timeout_s is waited", "s", positive=True),
    Param("udp_attempts", int, 3, "udp backend: tries per exchange", min=1),
    Param("heartbeat_period_s", float, HEARTBEAT_PERIOD_S, "udp backend: heartbeat period "
          "(the DAQ emulator millctl starts gets it too)", "s", positive=True),
    Param("heartbeat_timeout_s", float, HEARTBEAT_TIMEOUT_S, "udp backend: no DAQ heartbeat "
          "this long is a fault; the DAQ emulator millctl starts goes safe after as long "
          "without the driver's", "s", positive=True),
    Param("udp_loss_rate", float, 0.0, "udp backend, tests only: drop this share of the "
          "datagrams sent", min=0.0, max=0.99),
)

DRIVER = BACKEND + Schema(
    Param("autostart", bool, False, "configure and activate at start (else wait for a "
          "lifecycle manager)"),
)

AXIS_DRIVER = DRIVER + PLANT


def backend_kwargs(values: dict) -> dict:
    """The `udp` backend's constructor arguments from declared `BACKEND` parameters."""
    return {"address": values["address"], "timeout_s": values["udp_timeout_s"],
            "attempts": values["udp_attempts"],
            "heartbeat_period_s": values["heartbeat_period_s"],
            "heartbeat_timeout_s": values["heartbeat_timeout_s"],
            "loss_rate": values["udp_loss_rate"],
            "handshake_timeout_s": values["udp_handshake_timeout_s"]}
