"""Safety of the node graph, end to end (real rclpy, real DDS, real bags): NaN / inf commands,
the following error, the travel limits and the e-stop trip in lockstep (a killed controller:
test_killed.py). Every trip must show in the bag as a /mill/fault, stop the
trajectory (setpoint held at rest) and put the machine in its safe state: amplifiers
disabled through the backend and the brake engaged (the simulated plant then stops moving:
its true position is frozen), 0 V written.

Pass/fail never depends on wall-clock figures: ticks are counted from the bag's stamps; wall
clock only bounds the waiting (generously). `pytest -m safety` runs these tests alone.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import re
from pathlib import Path

import numpy as np
import pytest

from mill_bag.bagio import RunData, raw_messages, read_run
from mill_common import contract as c
from mill_graph import graph
from mill_sim.scenario import Scenario, parse_scenario

from .conftest import short_scenario
from .safety_nodes import BadCommandAxis, EstopAt, overrides

pytestmark = pytest.mark.safety

_ids = itertools.count()


@pytest.fixture
def safety_domain() -> int:
    """A ROS domain id in 150..230 (this file's range), distinct per test, pid-salted."""
    return 150 + (os.getpid() * 7 + next(_ids)) % 81


@pytest.fixture
def ros_domain(safety_domain, monkeypatch) -> int:
    """The domain for a composed run in this process: run_composed writes the ROS_* variables
    (domain, localhost-only discovery) into os.environ; monkeypatch restores them after."""
    for k, v in graph.ros_env(safety_domain).items():
        if k.startswith("ROS_"):
            monkeypatch.setenv(k, v)
    monkeypatch.delenv("ROS_LOCALHOST_ONLY", raising=False)
    return safety_domain


# -- helpers ---------------------------------------------------------------------------------
def scenario(extra: str = "", **replace: str) -> Scenario:
    text = short_scenario(extra=extra)
    for old, new in replace.items():
        assert old in text
        text = text.replace(old, new)
    return parse_scenario(text, "safety")


def period(scn: Scenario) -> int:
    return c.period_ns(scn.rate_hz)


def tick_of(scn: Scenario, stamp_ns: int) -> int:
    k, rem = divmod(stamp_ns - scn.t0_ns, period(scn))
    assert rem == 0, stamp_ns
    return k


def row(run: RunData, scn: Scenario, k: int) -> int:
    """Index of tick k in the bag's arrays."""
    i = int(np.searchsorted(run.stamps_ns, scn.t0_ns + k * period(scn)))
    assert run.stamps_ns[i] == scn.t0_ns + k * period(scn), f"tick {k} not in the bag"
    return i


def faults_of(run: RunData, scn: Scenario) -> list[tuple[int, str, str, str]]:
    """(tick, axis, code, detail) of every fault in the bag, in stamp order."""
    return sorted((tick_of(scn, t), a, code, d) for t, a, code, d in run.faults)


def run_composed(scn: Scenario, tmp_path: Path, domain: int, replace: dict | None = None,
                 extra: tuple = ()) -> tuple[RunData, dict]:
    """A lockstep run, all nodes in this process; `replace` maps a node name to a factory
    (params -> node) that stands in for it. Returns the bag and the plant's run figures."""
    bag, stats = tmp_path / "bag", tmp_path / "stats.json"
    nodes = graph.plan(scn, bag, realtime=False, stats_file=stats)
    replace = replace or {}
    standins = [(lambda f=replace[n.name], p=n.params: f(p)) for n in nodes if n.name in replace]
    assert len(standins) == len(replace)
    kept = [n for n in nodes if n.name not in replace]
    graph.run_composed(kept, timeout_s=120, domain_id=domain, extra=[*standins, *extra])
    return read_run(bag), json.loads(stats.read_text())


def assert_safe_state(run: RunData, scn: Scenario, stats: dict, frozen_from: int) -> None:
    """Brake engaged from tick `frozen_from` (the simulated plant is not stepped: its true
    position stays put to the end of the bag), amplifiers disabled and 0 V written at the
    end of sampling (the plant's own figures, taken before the node's shutdown)."""
    i = row(run, scn, frozen_from)
    true = run.true_position[i:]
    true = true[np.isfinite(true).all(axis=1)]  # a real-time bag may end mid-tick
    assert len(true) >= 3
    assert (true == true[0]).all(), "the machine moved after the trip"
    assert stats["safe_state"] == {"amplifiers_enabled": False, "brake_engaged": True,
                                   "outputs_v": [0.0, 0.0, 0.0]}


def assert_trajectory_stopped(run: RunData, scn: Scenario, fault_tick: int,
                              within_ticks: int | None) -> int:
    """After the fault the setpoint comes to rest and holds its position to the end, where
    the planned path was still moving; returns the first held tick."""
    i0 = row(run, scn, fault_tick)
    vel, pos = run.setpoint_velocity[i0:], run.setpoint[i0:]
    ok = np.isfinite(vel).all(axis=1)
    vel, pos, stamps = vel[ok], pos[ok], run.stamps_ns[i0:][ok]
    at_rest = (vel == 0.0).all(axis=1)
    assert at_rest[-1], "the setpoint still moves at the end of the run"
    first = len(at_rest) - int(np.argmin(at_rest[::-1])) if not at_rest.all() else 0
    held_tick = tick_of(scn, int(stamps[first]))
    assert (pos[first:] == pos[first]).all()
    if within_ticks is not None:
        assert held_tick - fault_tick <= within_ticks
    planned = scn.trajectory.velocity[min(held_tick, scn.trajectory.n_ticks - 1)]
    assert np.abs(planned).max() > 1e-4, "pick a fault tick inside the motion"
    return held_tick


def assert_plant_faults(stats: dict, codes: list[str]) -> None:
    """The supervisor's own list of latched faults (the plant's run figures)."""
    assert stats["faults"] == codes


# -- a killed controller (real time and lockstep, separate processes): test_killed.py


# -- lockstep, composed in this process ----------------------------------------------------
BAD_TICK = 200


@pytest.mark.parametrize("bad", [math.nan, math.inf], ids=["nan", "inf"])
def test_non_finite_command_is_refused(tmp_path, ros_domain, bad):
    """The y controller sends NaN / inf at tick 200: NAN_COMMAND on y stamped that tick, 0 V
    out, amplifiers disabled, brake engaged, the trajectory stopped and held."""
    scn = scenario("duration_s: 0.5\n")
    stamp = scn.t0_ns + BAD_TICK * period(scn)

    def standin(params: dict):
        return BadCommandAxis("hinf_axis_y", stamp, bad, parameter_overrides=overrides(params))

    run, stats = run_composed(scn, tmp_path, ros_domain, replace={"hinf_axis_y": standin})
    assert len(run.stamps_ns) == scn.n_ticks  # the run completed, at 0 V after the trip
    faults = faults_of(run, scn)
    assert [f[:3] for f in faults] == [(BAD_TICK, "y", "NAN_COMMAND")]
    assert f"y command {bad} V refused" in faults[0][3]
    i = row(run, scn, BAD_TICK)
    assert np.isfinite(run.effort[:i]).all()  # what the controllers sent, as sent
    assert not np.isfinite(run.effort[i, 1])
    assert_plant_faults(stats, ["NAN_COMMAND"])
    assert_safe_state(run, scn, stats, frozen_from=BAD_TICK)
    # moving before the trip: the stop is the trip's doing
    assert (run.true_position[i - 1] != run.true_position[i - 2]).any()
    assert_trajectory_stopped(run, scn, BAD_TICK, within_ticks=3)


def test_following_error_trips_with_the_numbers(tmp_path, ros_domain):
    """A 2 um following-error limit: FOLLOWING_ERROR at the first tick where |r - y| exceeds
    it, on every axis that exceeds it there; the detail carries the bag's numbers."""
    limit_um = 2.0
    scn = scenario(f"duration_s: 0.5\nsafety: {{following_error_um: {limit_um}}}\n")
    run, stats = run_composed(scn, tmp_path, ros_domain)
    faults = faults_of(run, scn)
    assert faults and all(f[2] == "FOLLOWING_ERROR" for f in faults), faults
    k = faults[0][0]
    err = np.abs(run.setpoint - run.measured)
    lim = limit_um * 1e-6 * (1 + 1e-9)
    assert (err[:row(run, scn, k)] <= lim).all(), "an earlier excess went unnoticed"
    i = row(run, scn, k)
    over = {c.AXES[j] for j in range(3) if err[i, j] > lim}
    assert over and {f[1] for f in faults if f[0] == k} == over
    pat = re.compile(r"(\w) following error ([\d.]+) um exceeds ([\d.]+) um \(setpoint "
                     r"(-?[\d.]+) mm, measured (-?[\d.]+) mm\) at tick (\d+)")
    for tick, axis, _, detail in faults:
        m = pat.fullmatch(detail)
        assert m, detail
        j, i = c.AXES.index(axis), row(run, scn, tick)
        assert m[1] == axis and int(m[6]) == tick
        assert float(m[2]) == pytest.approx(err[i, j] * 1e6, abs=0.006)
        assert float(m[3]) == pytest.approx(limit_um)
        assert float(m[4]) == pytest.approx(run.setpoint[i, j] * 1e3, abs=6e-5)
        assert float(m[5]) == pytest.approx(run.measured[i, j] * 1e3, abs=6e-5)
    assert_safe_state(run, scn, stats, frozen_from=k)
    assert_trajectory_stopped(run, scn, k, within_ticks=3)


def test_travel_limit_trips_on_the_measured_position(tmp_path, ros_domain):
    """A 30 mm step at t = 0.1 s on the x and y encoders (the model's travel is +-25 mm on
    both): TRAVEL_LIMIT on x and on y (both published) at tick 100, nothing else; safe state;
    trajectory stopped."""
    scn = scenario("duration_s: 0.4\ndisturbance:\n"
                   "  - {type: step, amplitude_mm: 30, time_s: 0.1, axes: [x, y]}\n")
    for a in "xy":
        assert scn.machine.axes[a].travel_max_m == pytest.approx(0.025)
    run, stats = run_composed(scn, tmp_path, ros_domain)
    k = 100
    for j in (0, 1):
        assert run.measured[row(run, scn, k), j] > 0.025 >= run.measured[row(run, scn, k - 1), j]
    faults = faults_of(run, scn)
    assert [f[:3] for f in faults] == [(k, "x", "TRAVEL_LIMIT"), (k, "y", "TRAVEL_LIMIT")]
    for _, a, _, detail in faults:
        m = re.fullmatch(rf"{a} position ([\d.]+) mm above travel max 25\.0000 mm at tick {k}",
                         detail)
        assert m, detail
        j = c.AXES.index(a)
        assert float(m[1]) == pytest.approx(run.measured[row(run, scn, k), j] * 1e3, abs=6e-5)
    assert_plant_faults(stats, ["TRAVEL_LIMIT", "TRAVEL_LIMIT"])
    assert_safe_state(run, scn, stats, frozen_from=k)
    assert_trajectory_stopped(run, scn, k, within_ticks=3)


def test_estop_trips_and_stays_latched(tmp_path, ros_domain):
    """An e-stop pressed at tick 150 (std_msgs/Bool on /mill/estop from a node in this
    process) and released at tick 250: one ESTOP fault, the safe state to the end of the run
    (the release does not re-arm the machine), the trajectory stopped."""
    press, release = 150, 250
    scn = scenario("duration_s: 0.5\n")
    t = scn.t0_ns + press * period(scn)
    made: list[EstopAt] = []

    def make_estop():
        made.append(EstopAt(t, scn.t0_ns + release * period(scn)))
        return made[-1]

    run, stats = run_composed(scn, tmp_path, ros_domain, extra=(make_estop,))
    assert made and made[0].sent == [True, False]
    assert len(run.stamps_ns) == scn.n_ticks
    faults = faults_of(run, scn)
    assert [f[1:3] for f in faults] == [("", "ESTOP")], faults
    k = faults[0][0]
    assert press - 1 <= k < release  # stamped with the last tick applied before it arrived
    assert_plant_faults(stats, ["ESTOP"])
    # the output of tick k+1 is the first written with the brake engaged
    assert_safe_state(run, scn, stats, frozen_from=k + 1)
    assert (run.true_position[row(run, scn, press - 1)] !=
            run.true_position[row(run, scn, press - 2)]).any()
    assert_trajectory_stopped(run, scn, k, within_ticks=3)
    # both the press and the release are in the bag
    raw = raw_messages(tmp_path / "bag")[c.ESTOP.name]
    assert [bytes(d)[4] for _, d in raw] == [1, 0]
