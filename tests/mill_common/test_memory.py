"""What a process may still allocate (mill_common.memory): the machine's MemAvailable and,
under `ulimit -v`, the address space left, measured in real child processes."""

from __future__ import annotations

import subprocess
import sys

import pytest

from mill_common.memory import BudgetError, available_memory, check_memory, human_bytes

_CHILD = """
import resource, sys
limit = int(sys.argv[1])
if limit:
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
from mill_common.memory import available_memory, check_memory
free = available_memory()
try:
    check_memory(int(sys.argv[2]), "the work")
    print(free, "ok")
except ValueError as exc:
    print(free, exc)
"""


def _child(limit: int, need: int) -> tuple[int, str]:
    r = subprocess.run([sys.executable, "-c", _CHILD, str(limit), str(need)],
                       capture_output=True, text=True, timeout=60, check=True)
    free, verdict = r.stdout.split(" ", 1)
    return int(free), verdict.strip()


def test_the_address_space_limit_bounds_what_is_available():
    unlimited, _ = _child(0, 1)
    free, verdict = _child(2_000_000_000, 2_000_000_000)
    assert free < 2_000_000_000 and free < unlimited  # the mapped interpreter counts too
    assert verdict.startswith("the work needs about 2.0 GB of memory, ")
    assert verdict.endswith(f"{human_bytes(free)} available")
    assert _child(2_000_000_000, 100_000_000)[1] == "ok"


def test_check_memory_refuses_beyond_the_machine():
    free = available_memory()
    assert free is not None and free > 0
    check_memory(1, "nothing")
    with pytest.raises(BudgetError, match=r"^x needs about .* of memory, .* available$"):
        check_memory(free * 2, "x")


def test_human_bytes():
    assert [human_bytes(n) for n in (512, 4.1e9, 3.0159e15, 3.02e300)] == [
        "512 B", "4.1 GB", "3015.9 TB", "3.02e+288 TB"]
