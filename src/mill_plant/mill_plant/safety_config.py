"""The `safety:` section of a scenario: the machine side's trip limits, in SI.

Parsed here, by the package whose supervisor (`mill_plant.safety`) applies the limits; the
defaults are the plant node's parameters (`mill_plant.node_params.PLANT`), which carry the
same quantities in the same units, so a scenario, a params file and a hand-started node
mean one thing by each number.
"""

from __future__ import annotations

from dataclasses import dataclass

from mill_common.config import ConfigError, Section
from mill_plant.node_params import PLANT

__all__ = ["SafetyConfig", "parse_safety"]

_PLANT = PLANT.by_name


@dataclass(frozen=True)
class SafetyConfig:
    """Trip limits of the machine side (see mill_plant.safety)."""

    following_error_m: float = _PLANT["following_error_m"].default  # per axis [m]; 0 = off
    # real time: consecutive missed command ticks that trip
    watchdog_ticks: int = _PLANT["watchdog_ticks"].default
    # lockstep: a command missing this long trips [s]
    lockstep_timeout_s: float = _PLANT["lockstep_timeout_s"].default

    def plant_params(self) -> dict[str, float | int]:
        """The plant node's parameters that carry these limits."""
        return {"following_error_m": self.following_error_m,
                "watchdog_ticks": self.watchdog_ticks,
                "lockstep_timeout_s": self.lockstep_timeout_s}


def parse_safety(sec: Section) -> SafetyConfig:
    """A scenario's `safety:` section (`following_error` a length, `watchdog_ticks`,
    `lockstep_timeout` a time; each optional) as SI limits; ConfigError if invalid."""
    d = SafetyConfig()
    fe = sec.quantity("following_error", "length", default=d.following_error_m)
    if fe < 0:
        raise ConfigError(f"{sec.where}.following_error: must be >= 0 (0 = off)")
    cfg = SafetyConfig(fe, sec.integer("watchdog_ticks", d.watchdog_ticks, min=1),
                       sec.quantity("lockstep_timeout", "time", default=d.lockstep_timeout_s,
                                    positive=True))
    sec.finish()
    return cfg
