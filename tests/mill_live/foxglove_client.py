"""The live-view tests' Foxglove client: `client/client.mjs` under node (Foxglove's
@foxglove/ws-protocol client, @foxglove/rosmsg parser, @foxglove/rosmsg2-serialization
reader; installed by scripts/setup.sh with `npm ci`), its JSON lines collected here."""

from __future__ import annotations

import base64
import json
import shutil
import subprocess
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

CLIENT_DIR = Path(__file__).resolve().parent / "client"


def check_installed() -> None:
    """Fail (not skip) with what is missing: the tests must run wherever the suite does."""
    assert shutil.which("node"), "node not found: install nodejs and npm, then scripts/setup.sh"
    assert (CLIENT_DIR / "node_modules" / "@foxglove" / "ws-protocol").is_dir(), (
        f"the test client is not installed in {CLIENT_DIR}: run scripts/setup.sh (npm ci)")


class FoxgloveClient:
    """`node client.mjs URL [TOPIC ...]` in the background; `events` fills as it prints."""

    def __init__(self, url: str, topics: tuple[str, ...] = ()) -> None:
        check_installed()
        self.events: list[dict[str, Any]] = []
        self._proc = subprocess.Popen(["node", str(CLIENT_DIR / "client.mjs"), url, *topics],
                                      stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                      stderr=subprocess.PIPE, text=True)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self._proc.stdout is not None
        for line in self._proc.stdout:
            self.events.append(json.loads(line))

    def wait_for(self, what: Callable[[FoxgloveClient], bool], timeout: float = 30.0) -> None:
        """Wait until `what(self)` holds (AssertionError after `timeout` s)."""
        end = time.monotonic() + timeout
        while not what(self):
            if time.monotonic() > end or self._proc.poll() is not None:
                raise AssertionError(f"client: condition not met in {timeout} s; stderr: "
                                     f"{self.stderr()}; last events: {self.events[-5:]}")
            time.sleep(0.02)

    def of(self, event: str, topic: str | None = None) -> list[dict[str, Any]]:
        return [e for e in self.events if e["event"] == event
                and (topic is None or e.get("topic") == topic)]

    def messages(self, topic: str) -> list[dict[str, Any]]:
        return self.of("message", topic)

    def subscribed(self) -> set[str]:
        return {e["topic"] for e in self.of("subscribe")}

    def stderr(self) -> str:
        if self._proc.poll() is None or self._proc.stderr is None:
            return ""
        return self._proc.stderr.read()

    def close(self) -> None:
        """Close stdin (the client's signal to end), wait for it and its output."""
        if self._proc.poll() is None:
            assert self._proc.stdin is not None
            self._proc.stdin.close()
            try:
                self._proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
        self._reader.join(timeout=20)

    def __enter__(self) -> FoxgloveClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def payload(event: dict[str, Any]) -> bytes:
    """The bytes of a message event, as the server sent them."""
    return base64.b64decode(event["data"])


def plain(msg: Any) -> Any:
    """A rosbags message as the JSON the client prints for its decoded form (dicts, lists)."""
    if isinstance(msg, np.ndarray):
        return msg.tolist()
    if isinstance(msg, (list, tuple)):
        return [plain(v) for v in msg]
    fields = getattr(msg, "__dataclass_fields__", None)
    if fields is not None:
        return {k: plain(getattr(msg, k)) for k in fields if k != "__msgtype__"}
    return msg
