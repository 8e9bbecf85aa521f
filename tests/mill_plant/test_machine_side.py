"""MachineSide, the machine side's tick without ROS: the same numbers as the bare simulator,
faults reported once with the safe state, holds and watchdogs counted in ticks."""

from __future__ import annotations

from mill_common import contract as c
from mill_common.machine import load_machine_model
from mill_plant.backends import SimBackend
from mill_plant.disturbance import DisturbanceTable, Step
from mill_plant.machine_side import MachineSide, machine_limits
from mill_plant.sim import MachineSim

RATE, T0 = 1000.0, c.DEFAULT_T0_NS
MODEL = load_machine_model()


def sim(terms=(), n: int = 200) -> MachineSim:
    return MachineSim(MODEL, RATE, DisturbanceTable(list(terms), RATE, n, 0))


def side(terms=(), n: int = 200, following_error_m: float = 0.0, watchdog_ticks: int = 0,
         timeout_s: float = 5.0) -> MachineSide:
    backend = SimBackend(sim(terms, n))
    backend.open()
    backend.enable_amplifiers()
    backend.release_brake()
    return MachineSide(backend, machine_limits(MODEL, following_error_m, watchdog_ticks),
                       RATE, T0, n, timeout_s)


def test_samples_and_writes_equal_the_bare_simulator_bit_for_bit():
    bare, m = sim(), side()
    for k in range(50):
        u = (0.5 * (k % 7) - 1.0, 0.3, -0.2 * (k % 3))
        s = m.sample()
        assert s.k == k and s.t_ns == T0 + k * 1_000_000
        meas = bare.measure(k)
        assert s.measured == meas.measured and s.truth == (meas.true, meas.disturbance)
        assert m.apply(u) == []
        bare.apply(u)
    assert m.k == 50 and m.safety.tripped is None


def test_travel_limit_is_reported_once_and_the_machine_goes_safe():
    m = side([Step(0.030, 0.01, ("x",))])  # 30 mm on the x encoder at tick 10 (travel 25)
    for _ in range(10):
        m.sample()
        assert m.apply((1.0, 1.0, 1.0)) == []
    m.sample()
    faults = m.apply((1.0, 1.0, 1.0))
    assert [(f.axis, f.code) for f in faults] == [("x", "TRAVEL_LIMIT")]
    assert "at tick 10" in faults[0].detail
    assert m.safe_state_figures() == {"amplifiers_enabled": False, "brake_engaged": True,
                                      "outputs_v": [0.0, 0.0, 0.0]}
    m.sample()
    assert m.apply((1.0, 1.0, 1.0)) == []  # latched: not reported again, 0 V written
    assert m.outputs == (0.0, 0.0, 0.0)


def test_following_error_uses_the_setpoint_of_the_same_tick():
    m = side(following_error_m=1e-6)
    m.sample()
    m.note_setpoint(0, (0.5e-6, 0.0, 0.0))
    assert m.apply((0.0, 0.0, 0.0)) == []
    m.sample()
    m.note_setpoint(1, (0.0, -2e-6, 0.0))
    m.note_setpoint(0, (1.0, 1.0, 1.0))  # a past tick's setpoint is ignored
    faults = m.apply((0.0, 0.0, 0.0))
    assert [(f.axis, f.code) for f in faults] == [("y", "FOLLOWING_ERROR")]


def test_lockstep_clock_starts_at_the_sample_of_tick_0():
    m = side(timeout_s=0.5)
    assert m.overdue(1e6, []) == []  # nothing sampled yet: however long the wait, no trip
    m.sample(now_s=100.0)
    assert m.overdue(100.4, []) == []
    faults = m.overdue(100.6, ["y"])
    assert [(f.axis, f.code) for f in faults] == [("x", "WATCHDOG"), ("z", "WATCHDOG")]
    assert "no command for tick 0 within 0.5 s" in faults[0].detail


def test_lockstep_clock_restarts_with_each_sampled_tick():
    m = side(timeout_s=0.5)
    m.sample(now_s=0.0)
    m.apply((0.0, 0.0, 0.0))
    m.sample(now_s=10.0)
    assert m.overdue(10.4, []) == []
    assert len(m.overdue(10.6, [])) == 3


def test_lockstep_clock_counts_from_when_the_inputs_were_due():
    """The previous tick's commands came at 10.0 s, but the sample of this tick went out
    only at 11.0 s (a slow read, a fault's acknowledged publication): the commands are
    overdue from 11.0 s on, not from 10.0 s."""
    m = side(timeout_s=0.5)
    m.sample(now_s=9.9)
    m.apply((0.0, 0.0, 0.0))
    m.sample(now_s=10.0)
    m.inputs_due(11.0)
    assert m.overdue(11.4, []) == []
    faults = m.overdue(11.6, ["x", "z"])
    assert [(f.axis, f.code) for f in faults] == [("y", "WATCHDOG")]
    assert "no command for tick 1 within 0.5 s" in faults[0].detail
    m.inputs_due(20.0)  # latched: no second trip, however late
    assert m.overdue(30.0, []) == []


def test_realtime_holds_a_late_command_and_counts_the_miss():
    m = side(watchdog_ticks=3)
    m.sample()
    t0 = m.t_ns(0)
    u, on_time, faults = m.realtime_commands({"x": (t0, 1.0), "y": (t0, 2.0), "z": (t0, 3.0)},
                                             "xyz")
    assert u == (1.0, 2.0, 3.0) and on_time == ["x", "y", "z"] and faults == []
    m.apply(u)
    m.sample()
    # y's newest command is the one of tick 0: held; z has nothing this tick either
    u, on_time, faults = m.realtime_commands({"x": (m.t_ns(1), 1.5), "y": (t0, 2.0),
                                              "z": (t0, 3.0)}, "x")
    assert u == (1.5, 2.0, 3.0) and on_time == ["x"]
    assert m.misses.per_axis == {"x": 0, "y": 1, "z": 1}
    assert faults == []


def test_realtime_watchdog_trips_after_watchdog_ticks_without_a_command():
    m = side(watchdog_ticks=3)
    got = []
    for _ in range(3):
        m.sample()
        _, _, faults = m.realtime_commands({}, "xz")
        got += faults
        m.apply((0.0, 0.0, 0.0))
    assert [(f.axis, f.code) for f in got] == [("y", "WATCHDOG")]
    assert "no command for 3 consecutive ticks (limit 3) at tick 2" in got[0].detail


def test_estop_is_stamped_with_the_tick_before_the_one_awaited():
    m = side()
    for _ in range(5):
        m.sample()
        m.apply((0.0, 0.0, 0.0))
    m.sample()
    t, faults = m.estop(True)
    assert t == m.t_ns(4) and [f.code for f in faults] == ["ESTOP"]
    assert m.estop(True)[1] == []


def test_sampling_stops_after_n_ticks():
    m = side(n=3)
    for _ in range(3):
        assert m.sample() is not None
        m.apply((0.0, 0.0, 0.0))
    assert m.sample() is None and m.done
