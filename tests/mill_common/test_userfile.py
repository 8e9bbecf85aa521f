"""The one reader of user files (mill_common.userfile): regular files of bounded size, UTF-8,
every refusal one line and immediate (a FIFO or /dev/zero never blocks or fills memory)."""

from __future__ import annotations

import os
import socket
import time
from pathlib import Path

import pytest

from mill_common.config import ConfigError, load_yaml
from mill_common.userfile import MAX_YAML_BYTES, read_user_bytes, read_user_text


def test_a_regular_file_is_read_whole(tmp_path: Path) -> None:
    p = tmp_path / "a.yaml"
    p.write_bytes(b"a: 1\n" * 300_000)  # several read chunks
    assert read_user_text(p, "scenario") == "a: 1\n" * 300_000


def test_a_fifo_without_a_writer_is_refused_at_once(tmp_path: Path) -> None:
    fifo = tmp_path / "prog.ngc"
    os.mkfifo(fifo)
    t0 = time.monotonic()
    with pytest.raises(ConfigError, match=r"^cannot read part program .*prog\.ngc: it is a "
                                          r"FIFO, not a regular file$"):
        read_user_text(fifo, "part program")
    assert time.monotonic() - t0 < 1.0


@pytest.mark.parametrize(("path", "kind"), [("/dev/zero", "a character device"),
                                            ("/dev/null", "a character device"),
                                            ("/", "a directory")])
def test_devices_and_directories_are_refused(path: str, kind: str) -> None:
    with pytest.raises(ConfigError, match=f"it is {kind}, not a regular file"):
        read_user_bytes(path, "scenario", MAX_YAML_BYTES)


def test_a_socket_is_refused(tmp_path: Path) -> None:
    where = tmp_path / "s"
    with socket.socket(socket.AF_UNIX) as s:
        s.bind(str(where))  # open(2) itself refuses a socket
        with pytest.raises(ConfigError, match=r"^cannot read scenario .*/s: No such device or "
                                              r"address$"):
            read_user_bytes(where, "scenario", MAX_YAML_BYTES)


def test_a_missing_file_names_the_reason(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"^cannot read weights file .*none\.yaml: No such "
                                          r"file or directory$"):
        read_user_text(tmp_path / "none.yaml", "weights file")


def test_a_file_above_the_limit_is_refused_before_it_is_read(tmp_path: Path) -> None:
    p = tmp_path / "big.yaml"
    with open(p, "wb") as fh:
        fh.truncate(MAX_YAML_BYTES + 1)  # sparse: nothing to read had it been read
    with pytest.raises(ConfigError, match=r"^scenario .*big\.yaml: 4194305 bytes, above the "
                                          r"limit of 4 MiB$"):
        read_user_text(p, "scenario")
    assert read_user_bytes(p, "scenario", MAX_YAML_BYTES + 1)[:1] == b"\0"


def test_not_utf8_names_the_file_the_line_and_the_byte_offset(tmp_path: Path) -> None:
    p = tmp_path / "model.yaml"
    p.write_bytes(b"description: x\naxes:\n  x: \xe9t\xe9\n")
    with pytest.raises(ConfigError) as err:
        load_yaml(p, "machine model")
    assert str(err.value) == "model.yaml:3: not a text file (not UTF-8: byte 0xe9 at offset 26)"


def test_a_nul_byte_names_its_line_and_offset(tmp_path: Path) -> None:
    p = tmp_path / "k.yaml"
    p.write_bytes("a: é\nb: 1\0\n".encode())
    with pytest.raises(ConfigError, match=r"^k\.yaml:2: not a text file \(NUL byte at offset "
                                          r"10\)$"):
        read_user_text(p, "controller file")
