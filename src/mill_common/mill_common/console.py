"""What millctl says and how it fails: error types, log lines, progress, JSON output.

A leaf module (imports no other module of the project), so services and verbs can use it
without importing each other. Logs and progress go to stderr; stdout holds only results.
"""

from __future__ import annotations

import json
import math
import sys
from typing import Any

__all__ = ["UserError", "GraphError", "USER_ERRORS", "log", "Progress", "finite_or_none",
           "root_pairs", "emit_json"]


class UserError(Exception):
    """An error caused by the user's input: reported as one line, exit status 2."""


class GraphError(RuntimeError):
    """A node failed or a graph run did not complete (one line, exit status 2)."""


# Reported as `millctl: error: <message>` with exit status 2, never as a traceback; the
# cores' own error types (ConfigError, GateError, ...) are added by name in
# mill_cli.errors. A bare ValueError is a bug and keeps its traceback.
USER_ERRORS: tuple[type[BaseException], ...] = (UserError, GraphError, FileExistsError,
                                               FileNotFoundError)


def log(msg: str) -> None:
    """One line on stderr."""
    print(msg, file=sys.stderr, flush=True)


class Progress:
    """A progress line on stderr: each 10 % on a terminal (redrawn), each 25 % otherwise.

    Called as `progress(k, n)` with k of n ticks done; prints the first call, the first call
    at or past each step, and k == n.
    """

    def __init__(self, label: str, tty: bool | None = None) -> None:
        self.label = label
        self.tty = sys.stderr.isatty() if tty is None else tty
        self.step = 10 if self.tty else 25  # percent between lines
        self._shown = -1  # the last step index printed

    def __call__(self, k: int, n: int) -> None:
        pct = int(100 * k / max(n, 1))
        index = pct // self.step
        if index == self._shown and pct != 100:
            return
        if pct == 100 and self._shown == 100:
            return
        self._shown = 100 if pct == 100 else index
        end = "\r" if self.tty and pct < 100 else "\n"
        print(f"{self.label}: {pct:3d}% ({k}/{n} ticks)", end=end, file=sys.stderr,
              flush=True)


def finite_or_none(obj: Any) -> Any:
    """JSON has no NaN: replace non-finite floats by None, recursively (numpy scalars too)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite_or_none(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [finite_or_none(v) for v in obj]
    if getattr(obj, "ndim", None) == 0 and hasattr(obj, "item"):  # numpy scalar
        return finite_or_none(obj.item())
    return obj


def root_pairs(roots: Any) -> list[list[float]]:
    """Complex roots as [real, imag] pairs (JSON has no complex numbers)."""
    return [[float(complex(x).real), float(complex(x).imag)] for x in roots]


def emit_json(doc: Any) -> None:
    """The JSON document alone on stdout (non-finite numbers as null)."""
    print(json.dumps(finite_or_none(doc), indent=2))
