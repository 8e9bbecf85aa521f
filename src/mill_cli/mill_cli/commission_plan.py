"""How long commissioning runs the machine: the experiments' durations within a budget.

The plan is chosen before the first experiment from the machine-time budget (default
180 s): the longest identification period of `IDENT_PERIODS_S` whose experiments, with the
step tests at their longest (every rung of the ladder), fit it. The identification
multisine runs one faded-in transient period and `ident_repetitions` periods; the
verification one transient and `verify_repetitions`; the lowest line is 2 pi / period.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from mill_common.console import UserError
from mill_control.holding import HoldRule
from mill_sim.machine_runner import RETURN_SETTLE_S

__all__ = ["Plan", "IDENT_PERIODS_S", "plan_for_budget"]

IDENT_PERIODS_S = (16.0, 12.0, 10.0, 8.0, 6.0)


@dataclass(frozen=True)
class Plan:
    """Every experiment's duration and size (SI: s, m; fractions)."""

    box_m: float = 2e-3  # the safe box: start +- this on every axis
    listen_s: float = 4.0
    hold: HoldRule = field(default_factory=HoldRule)
    probe_period_s: float = 4.0
    probe_fraction: float = 0.25  # of the box: the probe's predicted RMS position bound x 3
    ident_period_s: float = 16.0
    ident_repetitions: int = 3
    verify_repetitions: int = 2
    lines_per_axis: int = 30
    working_fraction: float = 0.5  # of the box: the multisines' predicted peak position
    command_fraction: float = 0.5  # of the limit: their predicted peak command
    quiet_s: float = 6.0
    benchmark_s: float = 10.6  # the inclined circle's run (as planned at 1.6 mm/s)
    return_s: float = 0.0  # before each experiment on a machine that keeps its state: the
    # return to the start and the settle there (s, a typical figure)
    ident_settle_s: float = 4.0  # the settle before the identification and verification
    # runs on such a machine (s): the holding law's slow pull back kept off their low lines
    max_poles: int = 6
    order_tolerance: float = 0.5  # points of the verification fit
    robust_samples: int = 40
    seed: int = 0

    @property
    def following_error_m(self) -> float:
        """The experiments' following-error trip: above the box, so the box trips first
        when an axis leaves it, and the following error when the loop loses the axis."""
        return 1.5 * self.box_m

    @property
    def step_s(self) -> float:
        """One step test (s): the rule's window, the step at its start."""
        return self.hold.window_s

    def machine_time_s(self, rungs: int | None = None) -> float:
        """Machine time of the whole plan (s), the step tests with `rungs` tests (default
        the ladder's longest)."""
        n = self.hold.rungs if rungs is None else rungs
        experiments = 8 + n  # listen, the rungs, 3 probes, ident, verify, quiet, benchmark
        settles = 2 * (self.ident_settle_s - RETURN_SETTLE_S) if self.return_s else 0.0
        return (experiments * self.return_s + settles
                + self.listen_s + n * self.step_s + 3 * self.probe_period_s
                + self.ident_period_s * (1 + self.ident_repetitions)
                + self.ident_period_s * (1 + self.verify_repetitions)
                + self.quiet_s + self.benchmark_s)


def plan_for_budget(max_machine_s: float, box_m: float = 2e-3, seed: int = 0,
                    return_s: float = 0.0) -> Plan:
    """The plan with the longest identification period that fits the budget (s);
    `return_s`: each experiment's return to the start (s; 0 on a machine that starts every
    experiment at rest)."""
    base = Plan(box_m=box_m, seed=seed, return_s=return_s)
    for period in IDENT_PERIODS_S:
        p = replace(base, ident_period_s=period)
        if p.machine_time_s() <= max_machine_s:
            return p
    shortest = replace(base, ident_period_s=IDENT_PERIODS_S[-1])
    raise UserError(f"--max-machine-time-s {max_machine_s:g}: commissioning needs at least "
                    f"{shortest.machine_time_s():.0f} s of machine time")
