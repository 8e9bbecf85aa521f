"""Real process limits for tests: a command run under an address-space limit (`ulimit -v`),
as a user on a small machine or a container runs it, with a wall-time bound."""

from __future__ import annotations

import resource
import subprocess
import time
from collections.abc import Sequence
from pathlib import Path

GB4 = 4_000_000 * 1024  # `ulimit -v 4000000` (KiB), in bytes


def run_limited(argv: Sequence[str], cwd: Path, address_space: int, timeout_s: float
                ) -> tuple[subprocess.CompletedProcess, float]:
    """Run `argv` with RLIMIT_AS = `address_space` bytes (set in the child before exec, so
    its whole run is bounded); return the finished process and its wall time [s]. A run
    longer than `timeout_s` is killed and fails the caller (subprocess.TimeoutExpired)."""

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (address_space, address_space))

    t0 = time.monotonic()
    r = subprocess.run(list(argv), cwd=cwd, capture_output=True, text=True,
                       timeout=timeout_s, preexec_fn=limit)
    return r, time.monotonic() - t0
