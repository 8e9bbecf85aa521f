"""Checks of a node's `--ros-args` before it starts (rcl would stop with a traceback).

`check_ros_args(argv)` refuses, with one line, a `--params-file` that is missing or not a
YAML mapping, and a `-p name:=value` that is not `name:=<YAML value>`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import yaml

from mill_common.console import UserError

__all__ = ["check_ros_args"]


def _yaml_error(exc: yaml.YAMLError) -> str:
    mark = getattr(exc, "problem_mark", None)
    at = f" at line {mark.line + 1}" if mark is not None else ""
    return f"invalid YAML{at}: {getattr(exc, 'problem', None) or exc}"


def _check_params_file(path: str) -> None:
    from mill_common.config import ConfigError, GuardedLoader
    from mill_common.userfile import read_user_text

    p = Path(path)
    if not p.exists():
        raise UserError(f"--params-file: no such params file: {p}")
    try:  # the one reader of user files (a regular UTF-8 file of bounded size)
        doc = yaml.load(read_user_text(p, "params file"), Loader=GuardedLoader)
    except yaml.YAMLError as exc:
        raise UserError(f"--params-file {p}: {_yaml_error(exc)}") from None
    except ConfigError as exc:
        raise UserError(f"--params-file: {exc}") from None
    if not isinstance(doc, dict) or not all(
            isinstance(v, dict) and isinstance(v.get("ros__parameters", {}), dict)
            for v in doc.values()):
        raise UserError(f"--params-file {p}: expected node sections with ros__parameters "
                        "mappings (`<node>: {ros__parameters: {name: value}}`)")


def _check_param(rule: str) -> None:
    name, sep, value = rule.partition(":=")
    if not sep or not name.strip():
        raise UserError(f"-p {rule}: expected name:=value")
    from mill_common.config import GuardedLoader

    try:
        yaml.load(value, Loader=GuardedLoader)
    except yaml.YAMLError as exc:
        raise UserError(f"-p {rule}: the value is {_yaml_error(exc)}") from None


def check_ros_args(argv: Sequence[str]) -> None:
    """Check every `--ros-args ... [--]` section of `argv` (see the module docstring)."""
    inside = False
    args = list(argv)
    for i, tok in enumerate(args):
        if tok == "--ros-args":
            inside = True
            continue
        if tok == "--":
            inside = False
            continue
        if not inside:
            continue
        nxt = args[i + 1] if i + 1 < len(args) else None
        if tok in ("-p", "--param"):
            if nxt is None:
                raise UserError(f"{tok}: expected name:=value")
            _check_param(nxt)
        elif tok == "--params-file":
            if nxt is None:
                raise UserError("--params-file: expected a file")
            _check_params_file(nxt)
