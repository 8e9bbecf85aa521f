"""What millctl says and how it fails: error types, log lines, progress, JSON output.

A leaf module (imports no other module of the project), so services and verbs can use it
without importing each other. Logs and progress go to stderr; stdout holds only results.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Callable
from typing import Any

__all__ = ["UserError", "GraphError", "RunFault", "USER_ERRORS", "log", "Progress",
           "finite_or_none", "root_pairs", "emit_json", "shown", "one_line", "robust_streams"]


class UserError(Exception):
    """An error caused by the user's input: reported as one line, exit status 2."""


class GraphError(RuntimeError):
    """A node failed or a graph run did not complete (one line, exit status 2)."""


class RunFault(Exception):
    """A run ended by a fault that left no finished bag (its recorder died): reported as a
    `millctl: fault: <message>` line and `millctl: run ended by a fault (<codes>)<where>`,
    exit status 3, never as bad input. `codes`: the fault codes (`NODE_EXIT recorder`);
    `where`: what is kept and how to get it back."""

    def __init__(self, message: str, codes: tuple[str, ...] = (), where: str = "") -> None:
        super().__init__(message)
        self.codes = codes
        self.where = where


# Reported as `millctl: error: <message>` with exit status 2, never as a traceback; the
# cores' own error types (ConfigError, GateError, ...) are added by name in
# mill_cli.errors. A bare ValueError is a bug and keeps its traceback.
USER_ERRORS: tuple[type[BaseException], ...] = (UserError, GraphError, FileExistsError,
                                               FileNotFoundError)


def shown(value: object) -> str:
    """A path or name as a message shows it: as it is when printable, else quoted and
    escaped (`repr`: a newline, a control character, an undecodable byte), so a message
    stays one line and says exactly what was given."""
    text = str(value)
    return text if text.isprintable() else repr(text)


def one_line(msg: str) -> str:
    """`msg` on one line: line breaks and other control characters escaped."""
    return msg if msg.isprintable() else "".join(
        ch if ch.isprintable() else repr(ch)[1:-1] for ch in msg)


def robust_streams() -> None:
    """stdout and stderr never fail on a character their encoding lacks (a C locale's
    ASCII): it is written escaped (`errors="backslashreplace"`)."""
    for stream in (sys.stdout, sys.stderr):
        reconfigure = getattr(stream, "reconfigure", None)
        if reconfigure is not None:
            reconfigure(errors="backslashreplace")


def log(msg: str) -> None:
    """One line on stderr."""
    print(msg, file=sys.stderr, flush=True)


class Progress:
    """A run's progress on stderr, the same in every mode and verb.

    Called as `progress(k, n)` with k of n done (ticks, or `unit`). At a terminal one line,
    redrawn at most every `redraw_s` and at the end; off a terminal a line at the first call,
    at each 10 % and at the end. A line reads `LABEL:  40% (4096/10239 ticks, 8.5k ticks/s,
    0:01 left)`: the rate and the time left from the calls so far.
    """

    def __init__(self, label: str, tty: bool | None = None, unit: str = "ticks",
                 clock: Callable[[], float] = time.monotonic, redraw_s: float = 0.1) -> None:
        self.label, self.unit, self.clock, self.redraw_s = label, unit, clock, redraw_s
        self.tty = sys.stderr.isatty() if tty is None else tty
        self._shown = -1  # the last tenth printed (off a terminal)
        self._last_draw = -math.inf
        self._start: tuple[float, int] | None = None  # (time, k) of the first call
        self._done = False

    def __call__(self, k: int, n: int) -> None:
        if self._done:
            return
        now = self.clock()
        if self._start is None:
            self._start = (now, k)
        pct = int(100 * k / max(n, 1))
        final = k >= n
        if self.tty:
            if not final and now - self._last_draw < self.redraw_s:
                return
        elif not final and pct // 10 == self._shown:
            return
        self._shown, self._last_draw, self._done = pct // 10, now, final
        print(self.line(k, n, now), end="\n" if final or not self.tty else "\r",
              file=sys.stderr, flush=True)

    def line(self, k: int, n: int, now: float) -> str:
        """The progress text of k of n done at time `now`."""
        pct = int(100 * k / max(n, 1))
        text = f"{self.label}: {pct:3d}% ({k}/{n} {self.unit}"
        t0, k0 = self._start if self._start is not None else (now, k)
        if now > t0 and k > k0:
            rate = (k - k0) / (now - t0)
            text += f", {_short(rate)} {self.unit}/s"
            if k < n:
                text += f", {_clock(max(n - k, 0) / rate)} left"
        return text + ")"


def _short(x: float) -> str:
    """A rate in three significant digits with k/M: 8.52k, 1.46M, 312."""
    for scale, suffix in ((1e6, "M"), (1e3, "k")):
        if x >= scale:
            return f"{x / scale:.3g}{suffix}"
    return f"{x:.3g}"


def _clock(s: float) -> str:
    """Seconds as m:ss (h:mm:ss from an hour)."""
    s = round(s)
    h, rem = divmod(s, 3600)
    m, sec = divmod(rem, 60)
    return f"{h}:{m:02d}:{sec:02d}" if h else f"{m}:{sec:02d}"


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
