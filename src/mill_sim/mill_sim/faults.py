"""How a run that ended by a fault is told: lines on stderr, exit status 3, a marked row.

A run ends by a fault when its bag holds a /mill/fault (a safety trip: ESTOP, NAN_COMMAND,
FOLLOWING_ERROR, TRAVEL_LIMIT, WATCHDOG) or when a node died mid-run (a killed controller:
the plant's watchdog then trips, see `graph.run_processes`; `NODE_EXIT <node>`) or was found
stopped when the watchdog tripped (SIGSTOP: `NODE_STOPPED <node>`). Its bag is kept, summary.json
lists the faults (`faults`) and the dead nodes (`node_exits`); millctl prints one
`millctl: fault: ...` line per fault and per dead node, then `millctl: run ended by a fault`,
and exits with status 3, after the table or JSON on stdout.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

__all__ = ["EXIT_FAULT", "fault_codes", "fault_lines", "report_faults"]

EXIT_FAULT = 3


def fault_codes(summary: dict[str, Any]) -> list[str]:
    """The run's fault codes in order (`WATCHDOG y`, ...), then `NODE_EXIT <node>` for each
    node that died mid-run; empty for a clean run."""
    codes = [f"{f['code']} {f['axis']}".strip() for f in summary.get("faults") or []]
    codes += [f"{e.get('code', 'NODE_EXIT')} {e['node']}" for e in summary.get("node_exits")
              or []]
    return codes


def fault_lines(summary: dict[str, Any]) -> list[str]:
    """The stderr lines (without the `millctl: ` prefix) of one faulted run; [] if clean."""
    name = summary.get("scenario", "run")
    lines = [f"fault: {name}: {f['code']}{' ' + f['axis'] if f['axis'] else ''}: {f['detail']}"
             for f in summary.get("faults") or []]
    lines += [f"fault: {name}: {e['message']}" for e in summary.get("node_exits") or []]
    if lines:
        where = f"; the bag is kept: {summary['bag']}" if summary.get("bag") else ""
        lines.append(f"run ended by a fault ({', '.join(fault_codes(summary))}){where}")
    return lines


def report_faults(summaries: Iterable[dict[str, Any]], log: Callable[[str], None]) -> int:
    """Log the fault lines of every faulted run ("millctl: " prefixed); the exit status:
    EXIT_FAULT if any run ended by a fault, else 0."""
    status = 0
    for s in summaries:
        for line in fault_lines(s):
            log(f"millctl: {line}")
            status = EXIT_FAULT
    return status
