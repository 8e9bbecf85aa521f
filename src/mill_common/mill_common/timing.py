"""A scenario's tick timing: the control rate and the stamp of tick 0, read from its text
the one way the scenario loader, the trajectory node and the plant all use."""

from __future__ import annotations

from mill_common.config import ConfigError, Section
from mill_common.contract import DEFAULT_T0_NS

__all__ = ["MAX_RATE_HZ", "MIN_RATE_HZ", "scenario_timing", "check_node_timing"]

MAX_RATE_HZ = 1e6  # a 1 us period; stamps are integer ns
MIN_RATE_HZ = 1.0  # a 1 s period: slower is no control loop (and 1e-300 Hz has no period)


def scenario_timing(top: Section, name: str) -> tuple[float, int]:
    """(rate_hz, t0_ns) of a scenario's top section: `rate_hz` (Hz, required) and `t0`
    (a time, default 1 s: a zero stamp reads as no time yet); ConfigError if invalid."""
    rate = top.number("rate_hz", min=MIN_RATE_HZ, max=MAX_RATE_HZ)
    t0_s = top.quantity("t0", "time", default=DEFAULT_T0_NS / 1e9)
    if not 0 < t0_s < 2**31:
        raise ConfigError(f"{name}.t0: must be > 0 and below {2**31} s, got {t0_s:g} s")
    t0_ns = round(t0_s * 1e9)
    if t0_ns <= 0:
        raise ConfigError(f"{name}.t0: must be > 0 (a zero stamp reads as no time yet)")
    return rate, t0_ns


def check_node_timing(top: Section, rate_hz: float, t0_ns: int) -> str:
    """"" if a node's `rate_hz` and `t0_ns` parameters agree with the scenario text it was
    given (`top`), else what differs (one line): a hand start must not stamp its ticks
    otherwise than the scenario it runs."""
    rate, t0 = scenario_timing(top, "scenario_text")
    if rate != rate_hz:
        return (f"parameter rate_hz: {rate_hz:g} Hz, but its scenario_text has rate_hz "
                f"{rate:g} (set both alike, or leave rate_hz to millctl)")
    if t0 != t0_ns:
        return (f"parameter t0_ns: {t0_ns}, but its scenario_text starts at t0 = {t0} ns "
                "(set both alike, or leave t0_ns to millctl)")
    return ""
