"""The docs' launch-free test recipe: examples/launch_free_test.py runs as written."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "launch_free_test.py"


def test_the_launch_free_example_passes(domain_id):
    res = subprocess.run([sys.executable, str(EXAMPLE), "--domain-id", str(domain_id)],
                         capture_output=True, text=True, timeout=240)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == ("launch_free_test: hinf_axis_x answered 50 ticks of a "
                                  "default-QoS publisher")
