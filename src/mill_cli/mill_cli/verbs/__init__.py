"""One module per millctl verb.

Each module here (names starting with `_` excepted) defines `ORDER` (its place in
`millctl --help`) and `register(sub)`, which adds its subparser to `sub` (an argparse
subparsers action) and sets `func` (args -> exit status). Adding a verb is adding a file;
cli.build_parser finds it. Heavy imports belong inside `func`, so `--help` stays quick.
"""

from __future__ import annotations

import importlib
import pkgutil
from types import ModuleType

__all__ = ["verb_modules"]


def verb_modules() -> list[ModuleType]:
    """The verb modules in help order."""
    mods = [importlib.import_module(f"{__name__}.{m.name}")
            for m in pkgutil.iter_modules(__path__) if not m.name.startswith("_")]
    return sorted(mods, key=lambda m: (m.ORDER, m.__name__))
