"""Argument checks shared by several verbs (errors are UserError: one line, exit 2)."""

from __future__ import annotations

from mill_common.console import UserError

__all__ = ["parse_axes"]


def parse_axes(text: str, flag: str = "--axes") -> list[str]:
    """Distinct axis letters from `text` (e.g. "xz"), in the given order."""
    axes = list(dict.fromkeys(text))
    if not axes or any(a not in "xyz" for a in axes):
        raise UserError(f"{flag}: expected letters from xyz, got {text!r}")
    return axes
