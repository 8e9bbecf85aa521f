"""The declarative parameter schema: typing, ranges, choices, one-line refusals."""

from __future__ import annotations

import pytest

from mill_common.paramschema import Param, ParameterError, Schema

RATE = Param("rate_hz", float, 1000.0, "control rate", "Hz", positive=True)
TICKS = Param("watchdog_ticks", int, 20, "ticks without a command that trip", min=1)
AXIS = Param("axis", str, "x", "axis", choices=("x", "y", "z"))


def test_an_integer_is_a_double_and_a_bool_is_no_number():
    assert RATE.check(500) == 500.0 and isinstance(RATE.check(500), float)
    with pytest.raises(ParameterError, match="parameter rate_hz: expected a number, got True"):
        RATE.check(True)
    with pytest.raises(ParameterError, match="parameter watchdog_ticks: expected an integer"):
        TICKS.check(True)


@pytest.mark.parametrize(("param", "value", "message"), [
    (RATE, 0.0, "parameter rate_hz: must be > 0, got 0.0"),
    (RATE, float("nan"), "parameter rate_hz: expected a finite number, got nan"),
    (TICKS, 0, "parameter watchdog_ticks: must be >= 1, got 0"),
    (AXIS, "w", "parameter axis: 'w' is not one of: x, y, z"),
])
def test_refusals_are_one_line_naming_the_parameter(param, value, message):
    with pytest.raises(ParameterError) as exc:
        param.check(value)
    assert str(exc.value) == message


def test_text_and_bounds_for_the_descriptor():
    assert RATE.text() == "control rate [Hz]" and RATE.lower == 0.0 and RATE.max is None
    assert AXIS.text() == "axis; one of: x, y, z"
    with pytest.raises(ParameterError):
        Param("bad", int, 0, "a default outside its range", min=1)


def test_schema_checks_known_names_in_order():
    s = Schema(RATE, TICKS, AXIS)
    assert s.check({"axis": "y", "rate_hz": 200}) == {"rate_hz": 200.0, "axis": "y"}
    with pytest.raises(ParameterError, match="unknown parameter 'rate'"):
        s.check({"rate": 1.0})
    assert s.defaults() == {"rate_hz": 1000.0, "watchdog_ticks": 20, "axis": "x"}
