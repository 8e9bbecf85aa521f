"""The graph's parameters come from each node's schema (offline: no nodes started).

Every parameter `graph.plan` sets is declared by its node and checked at plan time; the
nodes receive the scenario itself (the trajectory its stored text, the controllers its
`controller:` section) and rebuild what the offline loop builds from it; the params file
reads back to the checked values; `safety:` defaults are the plant node's."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from mill_common.paramschema import ParameterError
from mill_control.node_params import section_spec
from mill_graph import graph
from mill_plant.node_params import PLANT
from mill_plant.safety_config import SafetyConfig
from mill_sim.scenario import load_scenario, shipped_scenarios
from mill_trajectory.planning import scenario_trajectory
from mill_trajectory.sampler import TrajectoryTable

LAW_PARAMETERS = {"kp", "ki", "kd", "n", "gain_unit", "controller_file", "discretization",
                  "reduce_above_rad_s", "anti_windup", "excitation", "command_limit_v"}


def _plans(name: str):
    scn = load_scenario(name)
    bag = Path("/nonexistent/bag")
    yield scn, graph.plan(scn, bag)
    yield scn, graph.plan(scn, bag, plant="axis_driver", backend="udp")
    yield scn, graph.plan_manager(scn, bag)


@pytest.mark.parametrize("name", ["thesis_hinf", "thesis_ccpid_tuned", "contour_best",
                                  "ident_y", "cut_circle_hinf"])
def test_every_planned_parameter_is_declared_by_its_node(name, tmp_path):
    for scn, nodes in _plans(name):
        params = graph.write_params_file(nodes, tmp_path / "params.yaml")
        doc = yaml.safe_load(params.read_text())
        for n in nodes:
            schema = graph.node_schema(n.executable, n.params.get("axis", "x"))
            assert set(n.params) <= set(schema.names()), n.name
            # the file holds exactly the checked values (types and reprs survive)
            got = doc[n.name]["ros__parameters"]
            assert schema.check(got) == n.params == got, n.name
            if n.executable.endswith("_axis") or n.executable == "contour_error":
                # the law is the scenario's section, not gain parameters beside it
                assert not LAW_PARAMETERS & set(n.params), n.name
                machine, spec = section_spec(n.params)
                assert spec == scn.controller and machine.source == scn.machine.source


@pytest.mark.parametrize(("executable", "params", "message"), [
    ("pid_axis", {"axis": "y", "kpp": 1.0}, "unknown parameter 'kpp'"),
    ("hinf_axis", {"excitation": "{}"}, "unknown parameter 'excitation'"),
    ("trajectory", {"path_m": "{}"}, "unknown parameter 'path_m'"),
    ("plant_sim", {"rate_hz": "fast"}, "parameter rate_hz: expected a number, got 'fast'"),
    ("plant_sim", {"watchdog_ticks": 0}, "parameter watchdog_ticks: must be >= 1, got 0"),
    ("axis_driver", {"backend": "nidaq"}, "parameter backend: 'nidaq' is not one of: sim"),
    ("recorder", {"expected_ticks": 1.5}, "parameter expected_ticks: expected an integer"),
    ("contour_error", {"kp": -1.0}, "parameter kp: must be >= 0, got -1.0"),
])
def test_a_wrong_or_unknown_parameter_is_refused_at_plan_time(executable, params, message):
    with pytest.raises(ParameterError, match=message):
        graph.node_spec("pkg", executable, executable, params)


def test_an_integer_for_a_double_is_planned_as_a_double():
    spec = graph.node_spec("mill_plant", "plant_sim", "plant_sim", {"rate_hz": 500})
    assert spec.params == {"rate_hz": 500.0} and isinstance(spec.params["rate_hz"], float)


@pytest.mark.parametrize("name", ["thesis_hinf", "cut_circle_hinf"])
def test_the_trajectory_node_plans_the_scenario_text_as_the_loader(name):
    scn = load_scenario(name)
    node = next(n for n in graph.plan(scn, Path("/nonexistent")) if n.name == "trajectory")
    assert set(node.params) == {"rate_hz", "t0_ns", "scenario_text"}
    traj = scenario_trajectory(node.params["scenario_text"], node.params["rate_hz"])
    assert traj.n_ticks == scn.trajectory.n_ticks
    mine, loaders = TrajectoryTable(traj), TrajectoryTable(scn.trajectory)
    for k in range(0, scn.n_ticks + 10, 97):  # what the node publishes: the same floats
        assert mine.setpoint(k) == loaders.setpoint(k)


def test_safety_defaults_are_the_plant_nodes():
    d = SafetyConfig()
    assert d.watchdog_ticks == PLANT.by_name["watchdog_ticks"].default
    assert d.lockstep_timeout_s == PLANT.by_name["lockstep_timeout_s"].default
    assert d.following_error_m == PLANT.by_name["following_error_m"].default


def test_the_safety_section_reaches_the_plant_in_si_once(tmp_path):
    """`safety:` is parsed by mill_plant (metres, seconds) and the plan passes the same
    numbers to the plant's parameters of the same units."""
    text = (Path(__file__).resolve().parents[2] / "src/mill_bringup/scenarios/thesis_hinf.yaml"
            ).read_text() + "safety: {following_error_um: 2.5, lockstep_timeout_s: 3}\n"
    f = tmp_path / "s.yaml"
    f.write_text(text)
    scn = load_scenario(str(f))
    assert scn.safety.following_error_m == pytest.approx(2.5e-6, rel=1e-15)
    assert scn.safety.lockstep_timeout_s == 3.0
    plant = next(n for n in graph.plan(scn, tmp_path / "bag") if n.executable == "plant_sim")
    assert plant.params["following_error_m"] == scn.safety.following_error_m  # not re-scaled
    assert plant.params["lockstep_timeout_s"] == 3.0


def test_every_shipped_scenario_plans():
    for name in shipped_scenarios():
        if name != "program_default":  # a template for `millctl run PROGRAM.ngc`
            assert len(graph.plan(load_scenario(name), Path("/nonexistent"))) == 7


def test_the_plant_waits_for_the_planned_nodes_by_name():
    """The plant gets the names of the planned nodes that report readiness (mill/ready):
    every node but the recorder (its own ready signal) and the plant itself."""
    for _scn, nodes in list(_plans("thesis_ccpid_tuned"))[:2]:
        names = [n.name for n in nodes if n.package != "mill_plant" and n.name != "recorder"]
        plant = next(n for n in nodes if n.package == "mill_plant")
        assert plant.params["ready_nodes"].split() == names
        assert len(names) == 5 == yaml.safe_load(plant.params["graph_endpoints"])[
            "/mill/ready"][0]
