"""The LICENSE file is the Apache-2.0 text that every package.xml and setup.py declares."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_license_file_matches_the_declared_license():
    text = (ROOT / "LICENSE").read_text()
    assert text.lstrip().startswith("Apache License\n") and "Version 2.0, January 2004" in text
    assert "END OF TERMS AND CONDITIONS" in text
    pkgs = sorted(p.parent for p in (ROOT / "src").glob("*/package.xml"))
    assert len(pkgs) >= 6
    for pkg in pkgs:
        assert re.findall(r"<license>(.*?)</license>", (pkg / "package.xml").read_text()) == \
            ["Apache-2.0"], pkg.name
        if (pkg / "setup.py").is_file():
            assert "license='Apache-2.0'" in (pkg / "setup.py").read_text(), pkg.name
