"""Write the generated reference pages (docs/reference/*.md) from the code.

Run with the venv's Python after changing a verb, a flag, a node parameter or a topic:
`.venv/bin/python scripts/gen_reference.py`. `--check` exits 1 (naming the page) when a
page differs from what the code gives; the test suite runs the same comparison.
"""

from __future__ import annotations

import sys
from pathlib import Path

from mill_cli.reference import PAGES

DOCS = Path(__file__).resolve().parents[1] / "docs" / "reference"


def main(argv: list[str]) -> int:
    check = "--check" in argv
    stale = []
    for name, render in PAGES.items():
        text = render() + "\n"
        path = DOCS / name
        if check:
            if not path.is_file() or path.read_text() != text:
                stale.append(name)
        else:
            DOCS.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
    if stale:
        print(f"gen_reference: stale: {', '.join(stale)} (run scripts/gen_reference.py)",
              file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
