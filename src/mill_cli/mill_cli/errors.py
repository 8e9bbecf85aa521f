"""The project's error types that the CLI reports as one line (exit status 2), by name.

`console.USER_ERRORS` names the CLI's own; `user_errors()` adds those of the cores (file and
scenario contents, the stability gate, G-code, node parameters), imported only when an error
is being reported, so `--help` stays quick. A ValueError or any other exception outside these
is a bug and keeps its traceback.
"""

from __future__ import annotations

from mill_common.console import USER_ERRORS

__all__ = ["user_errors"]


def user_errors() -> tuple[type[BaseException], ...]:
    from mill_common.config import ConfigError
    from mill_control.gate import GateError
    from mill_trajectory.gcode import GcodeError

    return (*USER_ERRORS, ConfigError, GateError, GcodeError)
