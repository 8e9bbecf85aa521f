"""Parameter schemas of the controller nodes (`hinf_axis`, `pid_axis`, `contour_error`).

ROS-free: the nodes declare exactly these (`mill_ros.params.declare`) and the graph runner
checks the params file it writes against them (`mill_graph.graph.plan`). A node gets its
law one of two ways: `controller_yaml` (a scenario's `controller:` section) and `model`,
built by the offline loop's own builders (`specs.build_axis_law`, `build_cross_coupling`),
which is what `millctl run` passes; or, without a section, the law parameters of the node
(`controller_file`, `kp`, ...) that a user sets by hand for `ros2 run`.
"""

from __future__ import annotations

from typing import Any

from mill_common.contract import AXES
from mill_common.machine import MachineModel
from mill_common.paramschema import Param, ParameterError, Schema
from mill_common.timing import MAX_RATE_HZ, MIN_RATE_HZ
from mill_control.pid import GAIN_UNITS
from mill_control.specs import THESIS_CC, THESIS_PID, ControllerSpec, parse_controller_text

__all__ = ["AXIS", "SECTION", "hinf_axis_schema", "pid_axis_schema", "CONTOUR_ERROR",
           "HINF_AXIS", "section_spec"]

AXIS = Param("axis", str, "x", "axis this node controls", choices=AXES)
_RATE = Param("rate_hz", float, 1000.0, "control rate", "Hz", min=MIN_RATE_HZ,
          max=MAX_RATE_HZ)

# the scenario's law: when controller_yaml is given, the law parameters are not used
SECTION = Schema(
    Param("controller_yaml", str, "", "a scenario's controller section (YAML): when given, "
          "the law is built from it and `model` as the offline loop builds it, and the law "
          "parameters of this node are not used"),
    Param("model", str, "", "machine model file for controller_yaml (empty: the default)"),
)


_AXIS_COMMON = Schema(
    AXIS, _RATE,
    Param("command_limit_v", float, 10.0, "command limit (without controller_yaml; with it, "
          "the model's)", "V", positive=True),
    Param("cross_coupled", bool, False, "wait for /mill/cc_correction and add it to the "
          "command"),
)


def section_spec(values: dict[str, Any]) -> tuple[MachineModel, ControllerSpec]:
    """(machine, controller spec) of the `controller_yaml` and `model` parameters, parsed
    as the scenario loader parses a `controller:` section (rate: `rate_hz`)."""
    try:
        return parse_controller_text(values["controller_yaml"], values["model"] or None,
                                     values["rate_hz"])
    except ValueError as exc:
        raise ParameterError(f"parameter controller_yaml: {exc}") from None


def _gains(kp: float, ki: float, kd: float, n: float, what: str) -> Schema:
    """kp, ki, kd, n of a PID in the unit of `gain_unit` (parallel form P + I/s + D N s/(s+N))."""
    return Schema(
        Param("gain_unit", str, "V/mm", f"unit of the {what}gains: V per m, mm or um of error",
              choices=tuple(GAIN_UNITS)),
        Param("kp", float, kp, f"{what}proportional gain [gain_unit]", min=0.0),
        Param("ki", float, ki, f"{what}integral gain [gain_unit per s]", min=0.0),
        Param("kd", float, kd, f"{what}derivative gain [gain_unit s]", min=0.0),
        Param("n", float, n, f"{what}derivative filter", "rad/s", positive=True),
    )


HINF_AXIS = _AXIS_COMMON + Schema(
    Param("reduce_above_rad_s", float, 0.0, "DC-matched removal of modes above this; 0 = none",
          "rad/s", min=0.0),
    Param("controller_file", str, "published_hinf", "controller file (shipped name or path)"),
    Param("discretization", str, "tustin", "discretization of the controller",
          choices=("tustin", "zoh")),
    Param("anti_windup", bool, False, "conditioning anti-windup when clamped"),
) + SECTION


def hinf_axis_schema(axis: str = "x") -> Schema:
    """The `hinf_axis` parameters (the same for every axis)."""
    return HINF_AXIS


def pid_axis_schema(axis: str = "x") -> Schema:
    """The `pid_axis` parameters; the gains default to the source's table for `axis`."""
    return _AXIS_COMMON + _gains(*THESIS_PID[axis], "") + Schema(
        Param("anti_windup", bool, True, "conditional integration while clamped"),
    ) + SECTION


CONTOUR_ERROR = Schema(
    _RATE,
    Param("cross_coupled", bool, False, "run the cross-coupling PID and publish its correction"),
) + _gains(*THESIS_CC, "CC ") + Schema(
    Param("command_limit_v", float, 10.0, "CC output limit (without controller_yaml; with it, "
          "the smallest command limit of the model)", "V", positive=True),
) + SECTION
