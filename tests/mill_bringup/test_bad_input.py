"""The bad-input table: every hostile input that would give a traceback, a silent wrong run
or lost data. Each row must end with exit status 2 and exactly one `millctl: error: ...`
line (saying what is wrong), print no "Traceback", and leave the working directory as it
was (nothing partial written, nothing of the user's changed).

Rows run `cli.main` in this process (fast); the `millctl node` rows run the real command
(it replaces its process by the node's executable).
"""

from __future__ import annotations

import contextlib
import io
import os
import shutil
import subprocess
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest

from mill_bag.output import destination_lock
from mill_cli import cli
from mill_graph.rosenv import executable_path

from .conftest import short_scenario
from .small_fs import tmpfs

MILLCTL = str(executable_path("mill_bringup", "millctl"))  # ament index, as ros2 run


@dataclass(frozen=True)
class Row:
    id: str
    setup: Callable[[Path, Path], list[str]]  # (cwd, a finished bag to copy) -> argv
    expect: str  # in the error line
    subprocess: bool = False  # run the real millctl (for verbs that exec)


def scenario(cwd: Path, old: str = "", new: str = "", extra: str = "",
             name: str = "s.yaml") -> str:
    text = short_scenario(extra=extra)
    if old:
        assert old in text, old
        text = text.replace(old, new)
    p = cwd / name
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(text)
    return str(p)


def run(*args: str) -> Callable[..., list[str]]:
    return lambda cwd, bag: ["run", *args]


def run_scn(*args: str, old: str = "", new: str = "", extra: str = "") -> Callable:
    return lambda cwd, bag: ["run", scenario(cwd, old, new, extra), *args]


def copy_bag(cwd: Path, bag: Path, name: str = "b") -> Path:
    dst = cwd / name
    shutil.copytree(bag, dst)
    return dst


def bag_with(change: Callable[[Path], None], verb: list[str]) -> Callable:
    def setup(cwd: Path, bag: Path) -> list[str]:
        b = copy_bag(cwd, bag)
        change(b)
        return [*verb[:1], str(b), *verb[1:]]
    return setup


def truncate(b: Path) -> None:
    m = next(b.glob("*.mcap"))
    data = m.read_bytes()
    m.write_bytes(data[: len(data) // 2])


def empty(b: Path) -> None:
    next(b.glob("*.mcap")).write_bytes(b"")


def garbage(b: Path) -> None:
    next(b.glob("*.mcap")).write_bytes(os.urandom(5000))


def bad_metadata(b: Path) -> None:
    (b / "metadata.yaml").write_text("rosbag2_bagfile_information: [\n")


def in_dir(cwd: Path, name: str, content: str | None = None) -> Path:
    p = cwd / name
    if content is None:
        p.mkdir(parents=True)
    else:
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(content)
    return p


def params_file(cwd: Path, text: str | None) -> str:
    if text is None:
        return str(cwd / "missing.yaml")
    return str(in_dir(cwd, "p.yaml", text))


ROWS = [
    # -- output paths
    Row("out-empty", run_scn("--mode", "offline", "--out", ""), "--out is empty"),
    Row("out-under-a-file", lambda cwd, bag: (in_dir(cwd, "afile", "x"),
        ["run", scenario(cwd), "--mode", "offline", "--out", "afile/sub"])[1],
        "afile is not a directory"),
    Row("bags-is-a-file", lambda cwd, bag: (in_dir(cwd, "bags", "x"),
        ["run", scenario(cwd), "--mode", "offline"])[1], "bags is not a directory"),
    Row("out-exists", lambda cwd, bag: (in_dir(cwd, "mine"),
        ["run", scenario(cwd), "--mode", "offline", "--out", "mine"])[1],
        "refusing to overwrite"),
    Row("default-out-not-a-bag", lambda cwd, bag: (in_dir(cwd, "bags/s/keep.txt", "mine"),
        ["run", scenario(cwd), "--mode", "offline"])[1], "is not a bag of an earlier run"),
    Row("default-out-holds-a-fault", lambda cwd, bag: (
        in_dir(cwd, "bags/s/summary.json", '{"faults": [{"code": "WATCHDOG"}]}'),
        ["run", scenario(cwd), "--mode", "offline"])[1], "kept as evidence"),
    Row("default-out-holds-the-input", lambda cwd, bag: (
        in_dir(cwd, "bags/s/summary.json", "{}"),
        ["run", scenario(cwd, name="bags/s/s.yaml"), "--mode", "offline"])[1],
        "would replace the input"),
    Row("destination-locked", lambda cwd, bag: ["run", scenario(cwd), "--mode", "offline",
                                                 "--out", "locked"],
        "another run is writing"),
    Row("read-only-out-offline", lambda cwd, bag: ["run", scenario(cwd), "--mode", "offline",
                                                    "--out", "ro/bag"],
        "Read-only file system"),
    Row("full-out-offline", lambda cwd, bag: ["run", scenario(cwd), "--mode", "offline",
                                               "--out", "full/bag"],
        "No space left on device"),
    Row("read-only-out-graph", lambda cwd, bag: ["run", scenario(cwd), "--mode", "graph",
                                                  "--out", "ro/bag"],
        "Read-only file system"),
    Row("full-out-graph", lambda cwd, bag: ["run", scenario(cwd), "--mode", "graph",
                                             "--out", "full/bag"],
        "No space left on device"),
    # -- bounds, before anything is allocated
    Row("zero-ticks", run_scn("--mode", "offline", extra="duration_s: 0.0001\n"),
        "gives 0 ticks"),
    Row("t0-far", run_scn("--mode", "offline", extra="t0_s: 1e12\n"), "t0"),
    Row("rate-huge", run_scn("--mode", "offline", old="rate_hz: 1000", new="rate_hz: 1e12"),
        "rate_hz: must be <= 1e+06"),
    Row("diameter-huge", run_scn("--mode", "offline", old="diameter_mm: 1",
                                 new="diameter_mm: 1e9"), "travel limits"),
    Row("circle-5m", run_scn("--mode", "offline", old="diameter_mm: 1",
                             new="diameter_mm: 5000"), "travel limits"),
    Row("duration-1e7", run_scn("--mode", "offline", extra="duration_s: 1e7\n"),
        "above the limit of 2e+07 ticks"),
    Row("duration-1e5", run_scn("--mode", "offline", extra="duration_s: 100000\n"),
        "above the limit of 2e+07 ticks"),
    Row("jerk-tiny", run_scn("--mode", "offline", old="jerk_mm_s3: 800",
                             new="jerk_mm_s3: 1e-12"), "above the limit"),
    Row("max-ticks", run_scn("--mode", "offline", "--max-ticks", "100"),
        "above the limit of 100 ticks"),
    Row("memory-too-large", run_scn("--mode", "offline", "--max-ticks", "100000000000000",
                                    old="jerk_mm_s3: 800", new="jerk_mm_s3: 1e-20"),
        "of memory"),
    # -- units and small things
    Row("bare-diameter", run_scn("--mode", "offline", old="diameter_mm: 1",
                                 new="diameter: 0.001"), "did you mean 'diameter_mm'"),
    Row("bare-start", run_scn("--mode", "offline", old="start_mm: [0, 0, 0]",
                              new="start: [0, 0, 0]"), "did you mean 'start_mm'"),
    Row("duplicate-key", run_scn("--mode", "offline", old="seed: 3", new="seed: 3\nseed: 4"),
        "duplicate key 'seed' (lines 3 and 4)"),
    Row("domain-id-high", run_scn("--domain-id", "233"), "--domain-id: must be in 0..232"),
    Row("domain-id-negative", run_scn("--domain-id", "-1"), "--domain-id: must be in 0..232"),
    # -- part programs (G-code): the line of the bad word
    Row("gcode-400-digits", lambda cwd, bag: ["run", str(in_dir(
        cwd, "p.ngc", "G21\nG0 X" + "9" * 400 + "\n")), "--mode", "offline"],
        "p.ngc:2: number out of range in 'X9999"),
    Row("gcode-arabic-indic-digit", lambda cwd, bag: ["run", str(in_dir(
        cwd, "p.ngc", "G21\x0c\nG0 X\u0661\n")), "--mode", "offline"],
        "p.ngc:2: non-ASCII digit U+0661"),
    # -- report, recover, ident, synth on bad files
    Row("report-truncated", bag_with(truncate, ["report", "--no-plots"]), "cannot read"),
    Row("report-empty-mcap", bag_with(empty, ["report", "--no-plots"]), "cannot read"),
    Row("report-garbage-mcap", bag_with(garbage, ["report", "--no-plots"]), "cannot read"),
    Row("report-bad-metadata", bag_with(bad_metadata, ["report", "--no-plots"]),
        "cannot read"),
    Row("recover-a-file", lambda cwd, bag: ["recover", str(in_dir(cwd, "f.txt", "x"))],
        "is a file"),
    Row("ident-truncated", bag_with(truncate, ["ident", "--axis", "x", "--poles", "2",
                                               "--zeros", "1"]), "cannot read"),
    Row("ident-poles-0", lambda cwd, bag: ["ident", str(cwd / "no_bag"), "--axis", "x",
                                           "--poles", "0", "--zeros", "0"],
        "--poles: must be >= 1"),
    Row("ident-verify-not-an-experiment", lambda cwd, bag: [
        "ident", str(copy_bag(cwd, bag)), "--verify", str(copy_bag(cwd, bag, "v")),
        "--axis", "x", "--poles", "2", "--zeros", "1"], "not an excitation experiment"),
    Row("ident-out-read-only", lambda cwd, bag: [
        "ident", str(copy_bag(cwd, bag)), "--axis", "x", "--poles", "2", "--zeros", "1",
        "--out", "ro/model.yaml"], "Read-only file system"),
    Row("synth-time-limit", lambda cwd, bag: ["synth", "--axes", "x", "--time-limit-s",
                                              "0.01", "--out", "k.yaml"],
        "did not finish within 0.01 s"),
    Row("synth-out-read-only", lambda cwd, bag: ["synth", "--axes", "x",
                                                 "--out", "ro/k.yaml"],
        "Read-only file system"),
    # -- millctl node: checked before the node starts
    Row("node-params-file-missing", lambda cwd, bag: [
        "node", "mill_control", "hinf_axis", "--ros-args", "--params-file",
        params_file(cwd, None)], "no such params file", subprocess=True),
    Row("node-params-file-malformed", lambda cwd, bag: [
        "node", "mill_control", "hinf_axis", "--ros-args", "--params-file",
        params_file(cwd, "hinf_axis: {ros__parameters: [\n")], "invalid YAML",
        subprocess=True),
    Row("node-p-malformed", lambda cwd, bag: [
        "node", "mill_control", "hinf_axis", "--ros-args", "-p", "axis:=["],
        "-p axis:=[", subprocess=True),
]


@pytest.fixture(scope="module")
def finished_bag(tmp_path_factory) -> Path:
    """A short offline run's bag (not an excitation experiment)."""
    from mill_cli.runs import run_scenario

    d = tmp_path_factory.mktemp("finished")
    p = d / "circle.yaml"
    p.write_text(short_scenario())
    run_scenario(str(p), "offline", str(d / "circle"), plots=False)
    return d / "circle"


def _tree(root: Path) -> dict[str, bytes | None]:
    out: dict[str, bytes | None] = {}
    for p in sorted(root.rglob("*")):
        if p.is_mount() or any(q.is_mount() for q in p.parents if root in q.parents):
            continue
        out[str(p.relative_to(root))] = p.read_bytes() if p.is_file() else None
    return out


@contextlib.contextmanager
def _environment(row: Row, cwd: Path):
    """The mounts and locks some rows need."""
    with contextlib.ExitStack() as stack:
        if "read-only" in row.id:
            stack.enter_context(tmpfs(cwd / "ro", size="64m", read_only=True))
        if "full" in row.id:
            stack.enter_context(tmpfs(cwd / "full", size="64k", fill=True))
        if row.id == "destination-locked":
            stack.enter_context(destination_lock(cwd / "locked"))
        yield


def _call(argv: list[str], cwd: Path, sub: bool) -> tuple[int, str]:
    if sub:
        r = subprocess.run([MILLCTL, *argv], cwd=cwd, capture_output=True, text=True,
                           timeout=60)
        return r.returncode, r.stderr
    err = io.StringIO()
    old = Path.cwd()
    os.chdir(cwd)
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            try:
                status = cli.main(argv)
            except SystemExit as exc:  # argparse
                status = int(exc.code or 0)
            except BaseException:  # what the user would see: a traceback
                import traceback

                err.write(traceback.format_exc())
                status = 1
    finally:
        os.chdir(old)
    return status, err.getvalue()


@pytest.mark.parametrize("row", ROWS, ids=[r.id for r in ROWS])
def test_bad_input(row: Row, tmp_path: Path, finished_bag: Path):
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    with _environment(row, cwd):
        argv = row.setup(cwd, finished_bag)
        before = _tree(cwd)
        status, err = _call(argv, cwd, row.subprocess)
        after = _tree(cwd)
    assert "Traceback" not in err, err
    assert status == 2, err
    errors = [ln for ln in err.splitlines() if "error:" in ln]
    assert len(errors) == 1 and errors[0].startswith("millctl: error: "), err
    assert err.rstrip().splitlines()[-1] == errors[0], err
    assert row.expect in errors[0], err
    assert after == before, "the run left something behind or changed the user's files"
