"""The lifecycle of axis_driver: commands reach the hardware only while active."""

from __future__ import annotations

import pytest
from rclpy.parameter import Parameter


def test_lifecycle_transitions_drive_the_backend_safely(ros_context):
    from mill_plant.axis_driver_node import AxisDriverNode

    node = AxisDriverNode("axis_driver", context=ros_context, parameter_overrides=[
        Parameter("autostart", value=False), Parameter("n_ticks", value=10)])
    try:
        assert node.io is None  # unconfigured: no backend yet
        node.trigger_configure()
        backend = node.io.backend
        assert not backend.amplifiers_enabled and backend.brake_engaged  # fail-safe
        assert not node.io.running
        node.trigger_activate()
        assert backend.amplifiers_enabled and not backend.brake_engaged
        assert node.io.running
        node.trigger_deactivate()
        assert not backend.amplifiers_enabled and backend.brake_engaged
        assert not node.io.running
        node.trigger_cleanup()
    finally:
        node.destroy_node()


def test_unknown_backend_is_refused(ros_context):
    from mill_plant.axis_driver_node import AxisDriverNode
    from mill_ros.params import ParameterError

    with pytest.raises(ParameterError, match="parameter backend: 'nidaq' is not one of: sim"):
        AxisDriverNode("axis_driver", context=ros_context,
                       parameter_overrides=[Parameter("backend", value="nidaq")])


@pytest.mark.parametrize("params", [
    ["backend:=udp", "address:=host.invalid", "autostart:=true"],  # configure fails
    ["backend:=udp", "address:=nonsense:port"],  # the address's form, as given
    ["address:=nonsense:port"],  # checked whatever the backend
], ids=["unresolvable", "bad-form-udp", "bad-form-sim"])
def test_a_bad_address_is_one_error_line(tmp_path, domain_id, params):
    """The driver's own process: status 2 and exactly one `axis_driver: error:` line, no
    `[ERROR]` log line before it (a failed autostart says it in that line alone)."""
    import subprocess

    from mill_graph.rosenv import executable_path, ros_env

    args = [str(executable_path("mill_plant", "axis_driver")), "--ros-args"]
    for p in params:
        args += ["-p", p]
    r = subprocess.run(args, env=ros_env(domain_id), capture_output=True, text=True,
                       timeout=60, cwd=tmp_path)
    out = r.stdout + r.stderr
    assert r.returncode == 2, out
    errors = [ln for ln in out.splitlines() if "error" in ln.lower()]
    assert len(errors) == 1 and errors[0].startswith("axis_driver: error: "), out
    assert "address" in errors[0] and "Traceback" not in out
