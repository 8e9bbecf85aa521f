"""Tests for the safety supervisor (mill_plant.safety)."""

import math

import pytest

from mill_common.machine import load_machine_model
from mill_plant.backends import SimBackend
from mill_plant.disturbance import DisturbanceTable
from mill_plant.safety import (
    ESTOP,
    FAULT_CODES,
    FOLLOWING_ERROR,
    NAN_COMMAND,
    TRAVEL_LIMIT,
    WATCHDOG,
    Fault,
    SafetyLimits,
    SafetySupervisor,
    safe_state,
)
from mill_plant.sim import MachineSim

MODEL = load_machine_model()
FE = (50e-6, 50e-6, 20e-6)
ORIGIN = (0.0, 0.0, 0.0)


def limits(**kw) -> SafetyLimits:
    args = {"following_error_m": FE, "watchdog_ticks": 3} | kw
    return SafetyLimits.from_model(MODEL, **args)


def sup(**kw) -> SafetySupervisor:
    return SafetySupervisor(limits(**kw))


def test_limits_from_model():
    lim = limits()
    assert lim.command_limit_v == (10.0, 10.0, 10.0)
    assert lim.travel_min_m == pytest.approx((-25e-3, -25e-3, -15e-3), rel=1e-15)
    assert lim.travel_max_m == pytest.approx((25e-3, 25e-3, 15e-3), rel=1e-15)
    assert lim.following_error_m == FE and lim.watchdog_ticks == 3


@pytest.mark.parametrize("kw, match", [
    ({"command_limit_v": (10.0, 0.0, 10.0)}, "command_limit_v"),
    ({"command_limit_v": (10.0, 10.0)}, "expected 3"),
    ({"following_error_m": (1e-6, -1e-6, None)}, "following_error_m"),
    ({"travel_min_m": (0.0, 0.0, 1.0)}, "travel_min_m must be below"),
    ({"watchdog_ticks": -1}, "watchdog_ticks"),
    ({"watchdog_ticks": 2.5}, "watchdog_ticks"),
])
def test_limits_validated(kw, match):
    base = {"command_limit_v": (10.0, 10.0, 10.0), "following_error_m": None,
            "travel_min_m": (-1.0, -1.0, -1.0), "travel_max_m": (1.0, 1.0, 1.0),
            "watchdog_ticks": 0}
    with pytest.raises(ValueError, match=match):
        SafetyLimits(**(base | kw))


def test_fault_codes_and_axis_validated():
    assert FAULT_CODES == ("WATCHDOG", "FOLLOWING_ERROR", "TRAVEL_LIMIT", "NAN_COMMAND", "ESTOP",
                           "BACKEND")
    with pytest.raises(ValueError, match="unknown fault code"):
        Fault("x", "OVERHEAT", "")
    with pytest.raises(ValueError, match="fault axis"):
        Fault("w", ESTOP, "")


# -- commands -----------------------------------------------------------------------------

def test_command_limited_to_the_range():
    s = sup()
    assert s.check_command("x", 3.3) == (3.3, None)
    assert s.check_command("y", 12.5) == (10.0, None)
    assert s.check_command("z", -20.0) == (-10.0, None)
    assert s.check_command("x", 10.0) == (10.0, None)
    assert s.check_command("x", -10.0) == (-10.0, None)
    assert s.tripped is None  # limiting is not a fault
    with pytest.raises(ValueError, match="unknown axis 'w'"):
        s.check_command("w", 0.0)


@pytest.mark.parametrize("u", [math.nan, math.inf, -math.inf])
def test_nan_or_inf_command_refused(u):
    s = sup()
    out, f = s.check_command("y", u)
    assert out == 0.0
    assert f is s.tripped
    assert (f.axis, f.code) == ("y", NAN_COMMAND)
    assert str(u) in f.detail and "+-10 V" in f.detail
    assert s.check_command("y", 1.0) == (0.0, None)  # tripped: 0 V out


# -- measurement --------------------------------------------------------------------------

def test_travel_limit_above_max():
    s = sup()
    assert s.check_measurement(6, (24.9e-3, 0.0, 0.0)) is None
    assert s.check_measurement(7, (25e-3, -25e-3, 15e-3)) is None  # on the limit: ok
    f = s.check_measurement(8, (25.5e-3, 0.0, 0.0))
    assert (f.axis, f.code) == ("x", TRAVEL_LIMIT)
    assert f.detail == "x position 25.5000 mm above travel max 25.0000 mm at tick 8"
    assert s.tripped == f


def test_travel_limit_below_min_and_not_finite():
    s = sup()
    f = s.check_measurement(3, (0.0, 0.0, -15.25e-3))
    assert (f.axis, f.code) == ("z", TRAVEL_LIMIT)
    assert "-15.2500 mm below travel min -15.0000 mm" in f.detail
    f = sup().check_measurement(4, (0.0, math.nan, 0.0))
    assert (f.axis, f.code) == ("y", TRAVEL_LIMIT)
    assert "nan" in f.detail and "not finite" in f.detail


def test_following_error():
    s = sup()
    assert s.check_measurement(0, (1e-3, 1e-3, 0.0), (1.04e-3, 1.04e-3, 19e-6)) is None
    assert s.check_measurement(1, (1e-3, 1e-3, 0.0), None) is None  # no setpoint: no check
    f = s.check_measurement(12, (1e-3, 1.0612e-3, 0.0), (1e-3, 1e-3, 0.0))
    assert (f.axis, f.code) == ("y", FOLLOWING_ERROR)
    assert f.detail == ("y following error 61.20 um exceeds 50.00 um "
                        "(setpoint 1.0000 mm, measured 1.0612 mm) at tick 12")
    f = sup().check_measurement(2, ORIGIN, (0.0, 0.0, -21e-6))
    assert (f.axis, f.code) == ("z", FOLLOWING_ERROR) and "21.00 um exceeds 20.00 um" in f.detail
    f = sup().check_measurement(2, ORIGIN, (math.nan, 0.0, 0.0))
    assert (f.axis, f.code) == ("x", FOLLOWING_ERROR) and "nan" in f.detail


def test_following_error_off_per_axis_and_globally():
    big = (1e-3, 1e-3, 1e-3)
    s = SafetySupervisor(limits(following_error_m=(None, 50e-6, None)))
    assert s.check_measurement(0, ORIGIN, (1e-3, 0.0, 1e-3)) is None
    assert s.check_measurement(1, ORIGIN, big).axis == "y"
    assert SafetySupervisor(limits(following_error_m=None)).check_measurement(0, ORIGIN, big) \
        is None


# -- watchdog -----------------------------------------------------------------------------

def test_watchdog_counts_consecutive_misses_and_resets_on_arrival():
    s = sup(watchdog_ticks=3)
    all_axes = {"x", "y", "z"}
    assert s.end_tick(0, all_axes) is None
    assert s.end_tick(1, {"x", "z"}) is None  # y: 1
    assert s.end_tick(2, {"x", "z"}) is None  # y: 2
    assert s.missing_ticks("y") == 2
    s.command_arrived("y")  # the other API: arrival reported as it happens
    assert s.end_tick(3, {"x", "z"}) is None  # y back to 0
    assert s.missing_ticks("y") == 0
    assert s.end_tick(4, {"x", "z"}) is None  # y: 1
    assert s.end_tick(5, {"x", "z"}) is None  # y: 2
    f = s.end_tick(6, {"x", "z"})  # y: 3 -> trip
    assert (f.axis, f.code) == ("y", WATCHDOG)
    assert f.detail == "y: no command for 3 consecutive ticks (limit 3) at tick 6"
    assert s.end_tick(7, {"x", "z"}) is None  # reported once per (code, axis)
    assert s.tripped == f


def test_watchdog_counts_from_start_and_can_be_off():
    s = sup(watchdog_ticks=2)
    assert s.end_tick(0) is None
    assert s.end_tick(1).axis == "x"  # nothing ever arrived: x is reported first
    assert [f.axis for f in s.faults] == ["x", "y", "z"]
    off = sup(watchdog_ticks=0)
    assert all(off.end_tick(k) is None for k in range(100))
    assert off.missing_ticks("z") == 100
    with pytest.raises(ValueError, match="unknown axis"):
        off.end_tick(100, {"q"})


# -- e-stop, latching ---------------------------------------------------------------------

def test_estop_latched_and_reset_refused_while_active():
    s = sup()
    assert s.estop(False) is None
    f = s.estop(True)
    assert (f.axis, f.code, f.detail) == ("", ESTOP, "e-stop input active")
    assert s.estop(True) is None  # held: reported once
    assert s.reset() is False
    assert s.tripped == f
    assert s.estop(False) is None
    assert s.tripped == f  # released input: still latched
    assert s.check_command("x", 5.0) == (0.0, None)
    assert s.reset() is True
    assert s.tripped is None and s.faults == []
    assert s.check_command("x", 5.0) == (5.0, None)


def test_first_fault_wins_and_later_faults_are_recorded():
    s = sup()
    first = s.check_measurement(5, (0.0, 0.0, 16e-3))
    assert first.code == TRAVEL_LIMIT
    second = s.estop(True)
    assert second.code == ESTOP
    _, third = s.check_command("x", math.nan)
    assert third.code == NAN_COMMAND
    assert s.tripped is first
    assert s.faults == [first, second, third]
    assert s.check_measurement(6, (0.0, 0.0, 17e-3)) is None  # same (code, axis): once
    assert s.reset() is False
    s.estop(False)
    assert s.reset() is True and s.tripped is None
    assert s.check_measurement(7, (0.0, 0.0, 17e-3)).code == TRAVEL_LIMIT  # trips again


def test_external_trip():
    s = sup()
    f = Fault("z", WATCHDOG, "z: no command for tick 4 within 2 s (lockstep)")
    assert s.trip(f) is f and s.tripped is f
    assert s.trip(Fault("z", WATCHDOG, "again")) is None


def test_reset_clears_watchdog_counts():
    s = sup(watchdog_ticks=3)
    s.end_tick(0, {"x", "y"})
    s.end_tick(1, {"x", "y"})
    assert s.missing_ticks("z") == 2
    assert s.reset() is True
    assert s.missing_ticks("z") == 0
    assert s.end_tick(2, {"x", "y"}) is None


# -- safe state ---------------------------------------------------------------------------

def test_safe_state_on_the_sim_backend_is_idempotent():
    b = SimBackend(MachineSim(MODEL, 1000.0, DisturbanceTable([], 1000.0, 10, seed=0)))
    b.open()
    b.enable_amplifiers()
    b.release_brake()
    safe_state(b)
    assert not b.amplifiers_enabled and b.brake_engaged
    safe_state(b)
    assert not b.amplifiers_enabled and b.brake_engaged


class Recorder:
    def __init__(self, fail_disable: bool = False) -> None:
        self.calls: list[str] = []
        self.fail_disable = fail_disable

    def disable_amplifiers(self) -> None:
        self.calls.append("disable_amplifiers")
        if self.fail_disable:
            raise OSError("DAQ card gone")

    def engage_brake(self) -> None:
        self.calls.append("engage_brake")


def test_safe_state_order_and_brake_even_if_disable_fails():
    r = Recorder()
    safe_state(r)  # type: ignore[arg-type]
    assert r.calls == ["disable_amplifiers", "engage_brake"]
    r = Recorder(fail_disable=True)
    with pytest.raises(OSError, match="DAQ card gone"):
        safe_state(r)  # type: ignore[arg-type]
    assert r.calls == ["disable_amplifiers", "engage_brake"]
