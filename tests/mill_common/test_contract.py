"""Tests for the interface contract (mill_common.contract): stamps and topics."""

import pytest

from mill_common import contract
from mill_common.contract import (
    AXES,
    CC_CORRECTION,
    COMMANDS,
    DEFAULT_T0_NS,
    DISTURBANCE,
    MILL_MSG_TYPES,
    TRUE_POSITION,
    msg_definitions,
    period_ns,
    split_stamp,
    stamp_ns,
    tick_topics,
)


@pytest.mark.parametrize("k", [0, 1, 7, 999, 123_456, 10**9])
def test_stamp_ns_exact_integer(k):
    t = stamp_ns(k, 1000)
    assert type(t) is int
    assert t == 1_000_000_000 + k * 1_000_000


def test_stamp_ns_custom_t0_and_rates():
    assert DEFAULT_T0_NS == 1_000_000_000
    assert stamp_ns(0, 1000, t0_ns=0) == 0
    assert stamp_ns(3, 10_000, t0_ns=5) == 5 + 3 * 100_000
    assert stamp_ns(5, 3000) == 1_000_000_000 + 5 * 333_333
    # no float accumulation: a million ticks of 1/3000 s
    assert stamp_ns(1_000_000, 3000) == 1_000_000_000 + 333_333_000_000


def test_period_ns_rounding():
    assert period_ns(1000) == 1_000_000
    assert period_ns(3000) == 333_333  # 333333.33 rounds down
    assert period_ns(7) == 142_857_143  # 142857142.86 rounds up
    assert period_ns(1.5e9) == 1  # 0.67 ns
    assert type(period_ns(3000)) is int


@pytest.mark.parametrize("rate", [0, -1000, float("nan")])
def test_period_ns_refuses_bad_rate(rate):
    with pytest.raises(ValueError, match="rate must be > 0"):
        period_ns(rate)


def test_split_stamp():
    assert split_stamp(stamp_ns(1500, 1000)) == (2, 500_000_000)
    assert split_stamp(0) == (0, 0)
    assert split_stamp(999_999_999) == (0, 999_999_999)
    assert split_stamp(1_000_000_000) == (1, 0)
    sec, nsec = split_stamp(12_345_678_901_234)
    assert (sec, nsec) == (12_345, 678_901_234)
    assert sec * 1_000_000_000 + nsec == 12_345_678_901_234


def test_tick_topics_cross_coupled_vs_not():
    cc = tick_topics(True)
    plain = tick_topics(False)
    assert CC_CORRECTION in cc and CC_CORRECTION not in plain
    assert len(cc) == 9 and len(plain) == 8
    assert [t for t in cc if t is not CC_CORRECTION] == plain
    for a in AXES:
        assert COMMANDS[a] in plain
        assert COMMANDS[a].name == f"/mill/{a}/command"
    assert all(t.per_tick for t in cc)
    # the names are unique
    assert len({t.name for t in cc}) == len(cc)


def test_tick_topics_hardware_drops_sim_topics():
    hw = tick_topics(False, simulated=False)
    assert DISTURBANCE not in hw and TRUE_POSITION not in hw
    assert len(hw) == 6
    assert [t.name for t in hw] == ["/joint_states", "/mill/setpoint", "/mill/contour_error",
                                    "/mill/x/command", "/mill/y/command", "/mill/z/command"]
    assert len(tick_topics(True, simulated=False)) == 7


def test_non_tick_topics():
    assert not contract.FAULT.per_tick and not contract.ESTOP.per_tick
    assert not contract.SCENARIO.per_tick
    assert contract.FAULT not in tick_topics(True)


def test_msg_definitions_finds_mill_msgs():
    defs = msg_definitions()
    assert sorted(defs) == sorted(f"mill_msgs/msg/{n}" for n in
                                  ("Setpoint", "AxisCommand", "ContourError", "Fault"))
    assert len(MILL_MSG_TYPES) == 4
    for text in defs.values():
        assert "std_msgs/Header header" in text
    assert "float64 effort" in defs["mill_msgs/msg/AxisCommand"]
    assert "geometry_msgs/Vector3 tangent" in defs["mill_msgs/msg/Setpoint"]
    assert "geometry_msgs/Vector3 contour_error" in defs["mill_msgs/msg/ContourError"]
    assert "string code" in defs["mill_msgs/msg/Fault"]
    # every topic with a mill_msgs type has a definition
    types = {t.msgtype for t in tick_topics(True)} | {contract.FAULT.msgtype}
    assert {t for t in types if t.startswith("mill_msgs/")} == set(defs)


def test_nodes_use_relative_names_that_resolve_to_the_contract_in_the_root_namespace():
    for t in contract.CONTRACT_TOPICS.values():
        if t is contract.CLOCK:
            assert t.node_name == "/clock"
        else:
            assert t.name == "/" + t.node_name and not t.node_name.startswith("/")
    assert contract.SETPOINT.node_name == "mill/setpoint"
    assert contract.JOINT_STATES.node_name == "joint_states"
