"""The one reader of the files a user names (scenarios, controller, machine-model and weights
files, part programs, params files): a regular file of bounded size, read as UTF-8 text.

`read_user_text` opens without blocking (`O_NONBLOCK`: a FIFO with no writer would
otherwise wait forever), refuses anything `fstat` does not call a regular file (a FIFO,
`/dev/zero`, a directory, a socket), refuses a file larger than its limit before reading it
and again if it grew while being read, and decodes UTF-8 with an error that names the file,
the line and the byte offset. Every refusal is one line (`ConfigError`).
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from mill_common.config import ConfigError

__all__ = ["MAX_YAML_BYTES", "MAX_PROGRAM_BYTES", "decode_text", "read_user_bytes",
           "read_user_text"]

MAX_YAML_BYTES = 4 * 2**20  # a scenario, controller, model, weights or params file [bytes]
MAX_PROGRAM_BYTES = 64 * 2**20  # a part program [bytes]

_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO"),
          (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISSOCK, "a socket"))
_READ_BYTES = 1 << 20


def _mib(n: int) -> str:
    return f"{n / 2**20:g} MiB"


def read_user_bytes(path: str | Path, what: str, max_bytes: int) -> bytes:
    """The bytes of the regular file `path` (at most `max_bytes`); `what` names it in
    messages ("scenario", "part program", ...)."""
    p = Path(path)
    try:
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC | os.O_NOCTTY)
    except OSError as exc:
        raise ConfigError(f"cannot read {what} {p}: {exc.strerror}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            kind = next((k for test, k in _KINDS if test(st.st_mode)), "not a regular file")
            raise ConfigError(f"cannot read {what} {p}: it is {kind}, not a regular file")
        if st.st_size > max_bytes:
            raise ConfigError(f"{what} {p}: {st.st_size} bytes, above the limit of "
                              f"{_mib(max_bytes)}")
        chunks: list[bytes] = []
        total = 0
        while True:
            try:
                chunk = os.read(fd, min(_READ_BYTES, max_bytes + 1 - total))
            except OSError as exc:
                raise ConfigError(f"cannot read {what} {p}: {exc.strerror}") from None
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
            if total > max_bytes:
                raise ConfigError(f"{what} {p}: grew above the limit of {_mib(max_bytes)} "
                                  "while being read")
    finally:
        os.close(fd)
    return b"".join(chunks)


def decode_text(data: bytes, name: str) -> str:
    """`data` as UTF-8 text; refused with `NAME:LINE: ...` and the byte offset if it is not
    (NUL bytes included: no text file of the project holds one)."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise ConfigError(f"{name}:{line}: not a text file (not UTF-8: byte "
                          f"0x{data[exc.start]:02x} at offset {exc.start})") from None
    nul = text.find("\0")
    if nul >= 0:
        at = len(text[:nul].encode("utf-8"))
        line = text.count("\n", 0, nul) + 1
        raise ConfigError(f"{name}:{line}: not a text file (NUL byte at offset {at})")
    return text


def read_user_text(path: str | Path, what: str, max_bytes: int = MAX_YAML_BYTES,
                   name: str | None = None) -> str:
    """The UTF-8 text of the regular file `path` (see the module docstring); `name` is how
    decoding errors name it (default: the file's name)."""
    p = Path(path)
    return decode_text(read_user_bytes(p, what, max_bytes), name or p.name)
