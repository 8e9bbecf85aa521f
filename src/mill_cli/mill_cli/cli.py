"""millctl: the user's entry point (run scenarios, report on bags, synthesise controllers).

Progress and logs go to stderr; with --json, stdout holds only the JSON document. Bad input
gives one `millctl: error: ...` line and exit status 2 (a verb's argument errors too:
`millctl: error: robust: ...`); nothing partial is left behind. Both streams write what
their encoding lacks escaped (a C locale), and an argument that is no text in this locale
(undecodable bytes) is refused with one line.
The verbs are the modules of `mill_cli.verbs` (one file per verb).
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from typing import NoReturn

from mill_cli.verbs import verb_modules
from mill_common.console import USER_ERRORS, RunFault, one_line, robust_streams, shown

__all__ = ["build_parser", "main"]


PROG = "millctl"


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, exit 2
        verb = self.prog.split(" ", 1)[1:]  # a verb's parser: prog "millctl robust"
        where = f"{verb[0]}: " if verb else ""
        self.exit(2, f"{PROG}: error: {where}{one_line(message)}\n")


def _undecodable(argv: Sequence[str]) -> str | None:
    """The first argument that is no text (bytes the locale could not decode, kept as
    surrogates), or None."""
    for arg in argv:
        try:
            arg.encode("utf-8")
        except UnicodeEncodeError:
            return arg
    return None


def build_parser() -> argparse.ArgumentParser:
    """The millctl parser with every verb of mill_cli.verbs registered."""
    p = _Parser(prog=PROG, description=(__doc__ or "").split("\n")[0])
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for verb in verb_modules():
        verb.register(sub)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    robust_streams()
    bad = _undecodable(sys.argv[1:] if argv is None else argv)
    if bad is not None:
        print(f"{PROG}: error: the argument {shown(bad)} is not text in this locale "
              f"(file names are read as {sys.getfilesystemencoding()}): rename it, or run "
              "in a UTF-8 locale (LC_ALL=C.UTF-8)", file=sys.stderr)
        return 2
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except RunFault as exc:  # a node died and left no finished bag: a fault, not bad input
        from mill_sim.faults import EXIT_FAULT

        print(f"{PROG}: fault: {one_line(str(exc))}", file=sys.stderr)
        print(f"{PROG}: run ended by a fault ({', '.join(exc.codes) or 'NODE_EXIT'})"
              f"{one_line(exc.where)}", file=sys.stderr)
        return EXIT_FAULT
    except USER_ERRORS as exc:
        print(f"{PROG}: error: {one_line(str(exc))}", file=sys.stderr)
        return 2
    except Exception as exc:
        from mill_cli.errors import user_errors

        if not isinstance(exc, user_errors()):
            raise
        print(f"{PROG}: error: {one_line(str(exc))}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("millctl: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
