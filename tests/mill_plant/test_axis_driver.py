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
