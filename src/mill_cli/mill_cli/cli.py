"""millctl: the user's entry point (run scenarios, report on bags, synthesise controllers).

Progress and logs go to stderr; with --json, stdout holds only the JSON document. Bad input
gives one `millctl: error: ...` line and exit status 2; nothing partial is left behind.
The verbs are the modules of `mill_cli.verbs` (one file per verb).
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from typing import NoReturn

from mill_cli.verbs import verb_modules
from mill_common.console import USER_ERRORS

__all__ = ["build_parser", "main"]


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, exit 2
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    """The millctl parser with every verb of mill_cli.verbs registered."""
    p = _Parser(prog="millctl", description=(__doc__ or "").split("\n")[0])
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for verb in verb_modules():
        verb.register(sub)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except USER_ERRORS as exc:
        print(f"millctl: error: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:
        from mill_cli.errors import user_errors

        if not isinstance(exc, user_errors()):
            raise
        print(f"millctl: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("millctl: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
