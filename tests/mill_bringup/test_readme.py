"""The README as an entry point: short, its results table equal to the golden figures at its
printed precision, its bag-reading snippet runnable as written, no development history."""

from __future__ import annotations

import re
import subprocess
import sys

from mill_sim.longrun import run_offline
from mill_sim.scenario import load_scenario

from .conftest import README, ROOT
from .test_golden import GOLDEN as THESIS
from .test_golden_beyond import GOLDEN as BEYOND

# words of development history: a numbered session or issue, the next or the end of a session
HISTORY = re.compile(r"(?:session|issue) [0-9]+|(?:next|end of) session", re.IGNORECASE)


def _table() -> dict[str, tuple[str, str]]:
    """scenario -> (Ec ours, Ec source) as printed in the README's results table."""
    rows = {}
    for line in README.read_text().split("## Results", 1)[1].split("## ", 1)[0].splitlines():
        m = re.match(r"\| `(\w+)` \| [^|]+ \| ([0-9.]+) \| ([0-9.]+|-) \|$", line)
        if m:
            rows[m.group(1)] = (m.group(2), m.group(3))
    return rows


def test_the_readme_is_an_entry_point():
    text = README.read_text()
    assert len(text.splitlines()) <= 250
    for recipe in ("**A node by hand.**", "**A bag recorded and analysed.**",
                   "**The simulator swapped for the driver.**", "**A launch-free test script.**"):
        assert recipe in text


def test_the_results_table_is_the_golden_figures():
    rows = _table()
    assert len(rows) == 8
    golden = {**THESIS, **BEYOND}
    for name, (ours, _source) in rows.items():
        decimals = len(ours.split(".")[1])
        assert ours == f"{golden[name]['rms_um']['contour']:.{decimals}f}", name
    # the source's figures, as docs/thesis-facts.md gives them
    assert [rows[n][1] for n in ("thesis_ccpid", "thesis_ccpid_disturbed", "thesis_hinf",
                                 "thesis_hinf_disturbed")] == ["26.24", "108.32", "32.09",
                                                               "69.02"]


def test_the_bag_snippet_prints_the_reports_figure(tmp_path):
    snippet = README.read_text().split("```python\n", 1)[1].split("```", 1)[0]
    (tmp_path / "snippet.py").write_text(snippet)
    run_offline(load_scenario("thesis_hinf"), tmp_path / "bags" / "thesis_hinf")
    res = subprocess.run([sys.executable, "snippet.py"], cwd=tmp_path, capture_output=True,
                         text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    ec = THESIS["thesis_hinf"]["rms_um"]["contour"]
    assert res.stdout.strip() == f"10239 ticks, Ec RMS {ec:.2f} um"
    assert f"It prints `10239 ticks, Ec RMS {ec:.2f} um`" in README.read_text()


def test_no_document_comment_or_test_speaks_of_development_history():
    roots = [ROOT / "README.md", ROOT / "CONTRIBUTING.md", ROOT / "docs", ROOT / "src",
             ROOT / "tests", ROOT / "examples", ROOT / "benchmarks"]
    hits = []
    for root in roots:
        files = [root] if root.is_file() else [
            f for f in root.rglob("*") if f.suffix in (".py", ".md", ".yaml", ".ngc", ".txt")
            and ".egg-info" not in str(f)]
        for f in files:
            if f.name == "thesis-facts.md" or f == ROOT / "tests/mill_bringup/test_readme.py":
                continue  # the source's own facts; this test's pattern
            for n, line in enumerate(f.read_text(errors="replace").splitlines(), 1):
                if HISTORY.search(line):
                    hits.append(f"{f.relative_to(ROOT)}:{n}: {line.strip()[:80]}")
    assert hits == []
