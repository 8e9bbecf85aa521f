"""The readiness reports and the plant's check of them against the plan (pure)."""

from __future__ import annotations

from mill_common.readiness import parse_report, qualified_names, ready_report, unready

PLAN = {"/mill/setpoint": (1, 5), "/mill/x/command": (1, 2), "/joint_states": (1, 6)}


def test_a_report_round_trips_and_foreign_text_is_no_report():
    text = ready_report("/hinf_axis_x", {"/mill/x/command": 2},
                        {"/joint_states": 1, "/mill/setpoint": 1})
    doc = parse_report(text)
    assert doc == {"node": "/hinf_axis_x", "publishes": {"/mill/x/command": 2},
                   "subscribes": {"/joint_states": 1, "/mill/setpoint": 1}}
    assert parse_report("hello") is None and parse_report('{"node": 1}') is None


def test_unready_names_missing_nodes_and_short_matches():
    axis = parse_report(ready_report("/hinf_axis_x", {"/mill/x/command": 1},
                                     {"/joint_states": 1, "/mill/setpoint": 0}))
    traj = parse_report(ready_report("/trajectory", {"/mill/setpoint": 5},
                                     {"/joint_states": 1, "/not/planned": 0}))
    assert unready({"/hinf_axis_x": axis, "/trajectory": traj}, PLAN, 3) == [
        "2 of 3 nodes reported",
        "/hinf_axis_x: /mill/x/command matched 1 of 2 subscriptions",
        "/hinf_axis_x: /mill/setpoint matched 0 of 1 publishers"]
    axis["publishes"]["/mill/x/command"] = 3  # a viewer beside the plan's two is fine
    axis["subscribes"]["/mill/setpoint"] = 1
    assert unready({"/hinf_axis_x": axis, "/trajectory": traj}, PLAN, 2) == []


def test_a_named_plan_waits_for_its_nodes_an_extra_report_stands_in_for_none():
    full = parse_report(ready_report("/hinf_axis_x", {"/mill/x/command": 2},
                                     {"/mill/setpoint": 1}))
    extra = parse_report(ready_report("/viewer", {}, {"/mill/setpoint": 0}))
    reports = {"/hinf_axis_x": full, "/viewer": extra}
    assert unready(reports, PLAN, 2) == ["/viewer: /mill/setpoint matched 0 of 1 publishers"]
    del extra["subscribes"]["/mill/setpoint"]
    assert unready(reports, PLAN, 2) == []  # counted: the viewer stands in for /trajectory
    named = ["/hinf_axis_x", "/trajectory"]
    assert unready(reports, PLAN, named) == ["no report from /trajectory"]
    extra["subscribes"]["/mill/setpoint"] = 0  # another node's report is not checked
    reports["/trajectory"] = parse_report(ready_report("/trajectory", {"/mill/setpoint": 5}, {}))
    assert unready(reports, PLAN, named) == []


def test_node_names_resolve_in_the_plants_namespace():
    assert qualified_names("trajectory  /other/x hinf_axis_y", "/cell1") == [
        "/cell1/trajectory", "/other/x", "/cell1/hinf_axis_y"]
    assert qualified_names("trajectory", "/") == ["/trajectory"]
    assert qualified_names("", "/") == []
