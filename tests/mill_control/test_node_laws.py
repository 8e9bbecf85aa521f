"""The controller nodes' two ways to a law (real rclpy nodes in this process): the law
parameters a user sets by hand for `ros2 run`, and the scenario's `controller:` section
that `millctl run` passes, built exactly as the offline loop builds it."""

from __future__ import annotations

import pytest
from rclpy.parameter import Parameter

from mill_control.axis_node import HinfAxisNode, PidAxisNode
from mill_control.contour_node import ContourErrorNode
from mill_control.excited import Excited
from mill_control.loops import ContourLoop
from mill_control.specs import build_axis_law
from mill_ros.params import ParameterError
from mill_sim.scenario import load_scenario, section_text


def _node(cls, ctx, **params):
    return cls(cls.__name__.lower(), context=ctx,
               parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])


def _section(name: str) -> tuple:
    scn = load_scenario(name)
    return scn, {"controller_yaml": section_text(scn, "controller", None),
                 "model": scn.machine.source}


def _steps(law, n: int = 40) -> list[tuple[float, bool]]:
    """The law's output for a ramp reference and a lagging measurement."""
    return [law.step(1e-6 * k, 1e-3, 0.0, 0.8e-6 * k, 1e-4) for k in range(n)]


def test_hand_set_gains_and_the_axis_defaults(ros_context):
    y = _node(PidAxisNode, ros_context, axis="y")
    assert y.law.feedback.kp == pytest.approx(1.5e3)  # the source's table for y, V/mm
    node = _node(PidAxisNode, ros_context, axis="x", gain_unit="V/m", kp=250.0, ki=2.0,
                 kd=0.5, n=50.0, anti_windup=False)
    pid = node.law.feedback
    assert (pid.kp, pid.anti_windup) == (250.0, False)
    assert pid._ki_t == pytest.approx(2.0 / 1000.0) and pid._kd_n == pytest.approx(25.0)
    for n in (y, node):
        n.destroy_node()


@pytest.mark.parametrize(("name", "cls"), [("thesis_ccpid_tuned", PidAxisNode),
                                           ("thesis_hinf_ff", HinfAxisNode),
                                           ("contour_best", HinfAxisNode)])
def test_a_scenario_section_gives_the_offline_law(ros_context, name, cls):
    scn, section = _section(name)
    # the law parameters are not used once a section is given
    node = _node(cls, ros_context, axis="y", cross_coupled=scn.cross_coupled,
                 command_limit_v=0.5, **section)
    offline = build_axis_law(scn.controller, "y", scn.rate_hz, scn.machine)
    assert type(node.law.feedback) is type(offline.feedback)
    assert _steps(node.law) == _steps(offline)
    node.destroy_node()


def test_an_excitation_section_excites_its_axis_only(ros_context):
    scn, section = _section("ident_y")
    nodes = {a: _node(PidAxisNode, ros_context, axis=a, **section) for a in "xy"}
    assert isinstance(nodes["y"].law.feedback, Excited)
    assert not isinstance(nodes["x"].law.feedback, Excited)
    assert _steps(nodes["y"].law, 200) == _steps(
        build_axis_law(scn.controller, "y", scn.rate_hz, scn.machine), 200)
    for n in nodes.values():
        n.destroy_node()


def test_the_contour_node_builds_the_offline_cross_coupling(ros_context):
    scn, section = _section("thesis_ccpid_tuned")
    node = _node(ContourErrorNode, ros_context, cross_coupled=True, **section)
    limits = [scn.machine.axes[a].command_limit_v for a in "xyz"]
    offline = ContourLoop.from_spec(scn.controller, scn.rate_hz, min(limits), scn.machine)
    ref, meas, tan = (1e-3, 2e-3, 0.0), (0.9e-3, 2.05e-3, 1e-6), (0.6, 0.8, 0.0)
    for _ in range(30):
        assert node.loop.step(ref, meas, tan) == offline.step(ref, meas, tan)
    node.destroy_node()


def test_a_bad_section_is_one_line_naming_the_parameter(ros_context):
    with pytest.raises(ParameterError, match="parameter controller_yaml: controller.type"):
        _node(HinfAxisNode, ros_context, controller_yaml="{type: lqr}")
