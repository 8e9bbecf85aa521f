"""The /diagnostics content (pure part): levels, messages, figures."""

from __future__ import annotations

import math

from mill_common import diagnostics as d


def test_period_tally_counts_and_resets():
    t = d.PeriodTally()
    assert t.waiting_s(5.0) == 0.0
    for i in range(10):
        t.add(float(i), flagged=i % 4 == 0)
    assert t.close_period() == (10, 3) and t.close_period() == (0, 0)
    assert (t.total, t.flagged_total) == (10, 3) and t.waiting_s(11.5) == 2.5


def test_machine_status_levels():
    base = dict(ticks=100, period_ticks=100, faults=[], misses={"x": 0, "y": 0, "z": 0},
                period_misses={"x": 0, "y": 0, "z": 0}, latencies_s=[1e-3, 2e-3, 3e-3],
                waiting_s=0.0, realtime=False)
    ok = d.machine_status("plant_sim", **base)
    assert ok.level == d.OK and ok.message == "sampling in lockstep"
    assert dict(ok.values)["command latency p50 (s)"] == "0.002"
    late = d.machine_status("plant_sim", **{**base, "realtime": True,
                                            "period_misses": {"x": 2, "y": 0, "z": 1}})
    assert late.level == d.WARN and late.message == "3 command deadline misses in the last period"
    bad = d.machine_status("axis_driver", **{**base, "faults": ["WATCHDOG"]},
                           amplifiers_enabled=False)
    assert bad.level == d.ERROR and "WATCHDOG" in bad.message
    assert dict(bad.values)["amplifiers enabled"] == "false"
    idle = d.machine_status("plant_sim", **{**base, "ticks": 0, "latencies_s": []})
    assert idle.message == "waiting for the graph"
    assert dict(idle.values)["command latency p99 (s)"] == "nan"


def test_controller_status_saturation_share():
    s = d.controller_status("hinf_axis_z", "z", ticks=1000, period_ticks=1000,
                            period_saturated=260, saturated_total=300, waiting_s=0.25)
    assert s.level == d.WARN and s.message == "command saturated in 26.0 % of the last " \
                                              "period's ticks"
    assert dict(s.values)["saturation share in period (%)"] == "26"
    assert s.name == "hinf_axis_z: axis z controller" and s.hardware_id == "hinf_axis_z"
    assert d.controller_status("c", "x", ticks=5, period_ticks=5, period_saturated=0,
                               saturated_total=0, waiting_s=0).level == d.OK
    assert math.isnan(d.percentile([], 0.5)) and d.percentile([3.0, 1.0, 2.0], 0.99) == 3.0


def test_contour_status_and_period_max():
    worst = d.PeriodMax()
    for v in (1e-6, 3e-6, 2e-6):
        worst.add(v)
    assert worst.close_period() == 3e-6 and worst.close_period() == 0.0
    worst.add(1e-6)
    assert (worst.period, worst.total) == (1e-6, 3e-6)
    s = d.contour_status("contour_error", ticks=900, period_ticks=400, period_max_m=2.5e-6,
                         max_m=3e-6, cross_coupled=True, waiting_s=0.0)
    assert s.level == d.OK and s.message == "contour error and cross-coupling"
    assert s.name == "contour_error: contour" and s.hardware_id == "contour_error"
    v = dict(s.values)
    assert v["max contour error in period (um)"] == "2.5" and v["max contour error (um)"] == "3"
    assert v["cross-coupled"] == "true" and v["ticks in period"] == "400"
    idle = d.contour_status("c", ticks=0, period_ticks=0, period_max_m=0.0, max_m=0.0,
                            cross_coupled=False, waiting_s=0.0)
    assert idle.message == "waiting for the first measurement and setpoint"
