"""Each node's declarations are its schema (real rclpy nodes in this process): every node of
a plan, built from the planned parameters as a composed run builds it, declares exactly the
parameters of `graph.node_schema`, with the schema's types, descriptions and read_only."""

from __future__ import annotations

from pathlib import Path

import pytest
from rclpy.parameter import Parameter

from mill_graph import graph
from mill_ros.params import descriptor
from mill_sim.scenario import load_scenario

ROS_OWN = {"use_sim_time", "start_type_description_service"}  # what rclpy declares itself


@pytest.mark.parametrize(("name", "plant"), [("thesis_ccpid_tuned", "plant_sim"),
                                             ("thesis_hinf_cc", "axis_driver")])
def test_every_planned_node_declares_its_schema(ros_context, tmp_path: Path, name, plant):
    scn = load_scenario(name)
    nodes = graph.plan(scn, tmp_path / "bag", plant=plant) + graph.plan_manager(
        scn, tmp_path / "bag2")[1:]
    for n in nodes:
        params = {**n.params, "autostart": False} if n.executable == "axis_driver" else \
            n.params
        node = graph.node_class(n.package, n.executable)(
            n.name, context=ros_context,
            parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
        try:
            schema = graph.node_schema(n.executable, n.params.get("axis", "x"))
            declared = set(node._parameters) - ROS_OWN
            assert declared == set(schema.names()), n.name
            for p in schema:
                d = node.describe_parameter(p.name)
                want = descriptor(p)
                assert (d.type, d.description, d.read_only) == (
                    want.type, want.description, want.read_only), (n.name, p.name)
                assert node.get_parameter(p.name).value == params.get(p.name, p.default)
        finally:
            node.destroy_node()
