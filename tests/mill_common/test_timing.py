"""A scenario's tick timing (mill_common.timing) and the nodes that refuse parameters
disagreeing with the scenario text they were given (real rclpy)."""

from __future__ import annotations

import pytest
from rclpy.parameter import Parameter

from mill_common.config import ConfigError, parse_yaml
from mill_common.timing import check_node_timing, scenario_timing
from mill_ros.params import ParameterError

TEXT = "rate_hz: 1000\nt0_s: 2.5\npath: {type: hold}\nduration_s: 0.05\n"


def test_scenario_timing_reads_rate_and_t0():
    assert scenario_timing(parse_yaml(TEXT, "s"), "s") == (1000.0, 2_500_000_000)
    assert scenario_timing(parse_yaml("rate_hz: 500\n", "s"), "s") == (500.0, 1_000_000_000)
    with pytest.raises(ConfigError, match=r"^s\.t0: must be > 0"):
        scenario_timing(parse_yaml("rate_hz: 500\nt0_s: 0\n", "s"), "s")
    with pytest.raises(ConfigError, match="rate_hz"):
        scenario_timing(parse_yaml("rate_hz: 2e6\n", "s"), "s")


def test_check_node_timing_names_what_differs():
    top = parse_yaml(TEXT, "s")
    assert check_node_timing(top, 1000.0, 2_500_000_000) == ""
    assert check_node_timing(top, 500.0, 2_500_000_000).startswith(
        "parameter rate_hz: 500 Hz, but its scenario_text has rate_hz 1000")
    assert check_node_timing(top, 1000.0, 1_000_000_000).startswith(
        "parameter t0_ns: 1000000000, but its scenario_text starts at t0 = 2500000000 ns")


@pytest.mark.parametrize("node", ["trajectory", "plant_sim"])
def test_a_hand_started_node_refuses_a_rate_its_scenario_text_contradicts(ros_context, node):
    from mill_plant.plant_sim_node import PlantSimNode
    from mill_trajectory.trajectory_node import TrajectoryNode

    cls = {"trajectory": TrajectoryNode, "plant_sim": PlantSimNode}[node]
    params = [Parameter("scenario_text", value=TEXT), Parameter("rate_hz", value=500.0),
              Parameter("t0_ns", value=2_500_000_000)]
    with pytest.raises(ParameterError, match=r"^parameter rate_hz: 500 Hz, but its "):
        cls(node, context=ros_context, parameter_overrides=params)
    params[1] = Parameter("rate_hz", value=1000.0)
    cls(node, context=ros_context, parameter_overrides=params).destroy_node()  # agreeing
