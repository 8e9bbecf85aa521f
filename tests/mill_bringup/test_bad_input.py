"""The bad-input table: every hostile input that would give a traceback, a silent wrong run,
a hang or lost data. Each row must end with exit status 2 and exactly one
`millctl: error: ...` line (saying what is wrong; `alone`: and nothing else on stderr),
print no "Traceback", leave the working directory as it was (nothing partial written,
nothing of the user's changed, nothing made through a symbolic link) and end within its
time bound (`seconds`).

Rows run `cli.main` in this process (fast; a row past its bound is interrupted, so a hang
fails the row instead of the suite); the `millctl node` rows run the real command (it
replaces its process by the node's executable).
"""

from __future__ import annotations

import contextlib
import io
import os
import shutil
import signal
import subprocess
import time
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
    seconds: float = 60.0  # the row's time bound (s)
    alone: bool = False  # the error line is all of stderr (nothing printed before it)
    cwd: str = ""  # run in this subdirectory of the row's directory
    ro_content: Callable[[Path, Path], object] | None = None  # (ro mount, bag): its files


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


# -- output paths that followed links, blocked or wrote before failing; exits; extra lines
def planted_lock_link(cwd: Path, bag: Path) -> list[str]:
    """`bags/.s.lock` a symbolic link to a place outside bags/ (the run must not make it)."""
    in_dir(cwd, "bags")
    (cwd / "bags" / ".s.lock").symlink_to(cwd / "outside" / "made.lock")
    return ["run", scenario(cwd), "--mode", "offline"]


def fifo_lock(*argv: str) -> Callable[[Path, Path], list[str]]:
    """`bags/.s.lock` a FIFO (opening it for writing without a reader blocks forever)."""
    def setup(cwd: Path, bag: Path) -> list[str]:
        in_dir(cwd, "bags")
        os.mkfifo(cwd / "bags" / ".s.lock")
        return [a if a != "SCN" else scenario(cwd) for a in argv]
    return setup


def dangling_link(cwd: Path, name: str) -> str:
    (cwd / name).symlink_to(cwd / "target.yaml")
    return name


def two_bags(second: Callable[[Path, Path], Path]) -> Callable[[Path, Path], list[str]]:
    """`report good SECOND`: the good bag first, with plots: nothing may be written."""
    return lambda cwd, bag: ["report", str(copy_bag(cwd, bag, "good")), str(second(cwd, bag))]


def truncated_copy(cwd: Path, bag: Path) -> Path:
    b = copy_bag(cwd, bag, "t")
    truncate(b)
    return b


LONG = "a" * 300

ROWS += [
    Row("params-out-dangling-link", lambda cwd, bag: [
        "params", scenario(cwd), "--out", dangling_link(cwd, "link.yaml")],
        "is a symbolic link: refusing to write through it"),
    Row("lock-planted-symlink", planted_lock_link, "is not a lock file", alone=True),
    Row("params-out-under-a-file", lambda cwd, bag: (in_dir(cwd, "afile", "x"), [
        "params", scenario(cwd), "--out", "afile/p.yaml"])[1], "afile is not a directory"),
    Row("params-out-name-too-long", lambda cwd, bag: [
        "params", scenario(cwd), "--out", f"{LONG}.yaml"], "bytes long; at most"),
    Row("run-out-name-too-long", run_scn("--mode", "offline", "--out", LONG),
        "bytes long; at most", alone=True),
    Row("run-out-directory-too-long", run_scn("--mode", "offline", "--out", f"{LONG}/b"),
        "a directory name longer than", alone=True),
    Row("recover-makes-no-directory", lambda cwd, bag: ["recover", "nowhere/deep/bag"],
        "no such bag directory"),
    Row("report-good-then-no-bag", two_bags(lambda cwd, bag: cwd / "bad"),
        "not a rosbag2 directory"),
    Row("report-good-then-truncated", two_bags(truncated_copy), "cannot read"),
    Row("report-read-only-bag", lambda cwd, bag: ["report", "ro/b"], "Read-only file system",
        ro_content=lambda ro, bag: copy_bag(ro, bag)),
    Row("undecodable-argument", lambda cwd, bag: ["run", "lat\udce9.yaml", "--mode",
                                                  "offline"],
        "is not text in this locale", alone=True),
    Row("lock-is-a-fifo-run", fifo_lock("run", "SCN", "--mode", "offline"),
        "is not a lock file", seconds=30, alone=True),
    Row("lock-is-a-fifo-recover", fifo_lock("recover", "bags/s"), "is not a lock file",
        seconds=30, alone=True),
    Row("recover-list-a-file", lambda cwd, bag: ["recover", "--list",
                                                 str(in_dir(cwd, "f.txt", "x"))],
        "recover --list: not a directory", alone=True),
    Row("recover-list-missing", lambda cwd, bag: ["recover", "--list", "nothere"],
        "recover --list: no such directory", alone=True),
    Row("argparse-verb", lambda cwd, bag: ["robust"],
        "robust: the following arguments are required: SCENARIO", alone=True),
    Row("argparse-choice", lambda cwd, bag: ["run", "x", "--mode", "nope"],
        "run: argument --mode: invalid choice: 'nope'", alone=True),
    Row("argparse-command", lambda cwd, bag: ["nope"], "argument command: invalid choice",
        alone=True),
    Row("read-only-cwd-run", lambda cwd, bag: ["run", "s.yaml", "--mode", "offline"],
        "Read-only file system", cwd="ro", alone=True,
        ro_content=lambda ro, bag: scenario(ro)),
    Row("scenario-name-newline", lambda cwd, bag: [
        "run", scenario(cwd, name="a\nb.yaml"), "--mode", "offline"],
        "holds a control character", alone=True),
    Row("scenario-missing-newline", lambda cwd, bag: ["run", "no\nsuch", "--mode",
                                                      "offline"],
        "unknown scenario 'no\\nsuch'", alone=True),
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
def _environment(row: Row, cwd: Path, bag: Path):
    """The mounts and locks some rows need."""
    with contextlib.ExitStack() as stack:
        if "read-only" in row.id:
            content = (lambda ro: row.ro_content(ro, bag)) if row.ro_content else None
            stack.enter_context(tmpfs(cwd / "ro", size="64m", read_only=True,
                                      content=content))
        if "full" in row.id:
            stack.enter_context(tmpfs(cwd / "full", size="64k", fill=True))
        if row.id == "destination-locked":
            stack.enter_context(destination_lock(cwd / "locked"))
        yield


class _OverTime(BaseException):
    """A row past its time bound (never caught as an OSError or an Exception)."""


def _over_time(signum, frame):
    raise _OverTime("the row did not end within its time bound")


def _call(argv: list[str], cwd: Path, sub: bool, seconds: float = 60.0) -> tuple[int, str]:
    if sub:
        r = subprocess.run([MILLCTL, *argv], cwd=cwd, capture_output=True, text=True,
                           timeout=seconds)
        return r.returncode, r.stderr
    err = io.StringIO()
    old = Path.cwd()
    os.chdir(cwd)
    previous = signal.signal(signal.SIGALRM, _over_time)
    signal.setitimer(signal.ITIMER_REAL, seconds)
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
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
        os.chdir(old)
    return status, err.getvalue()


@pytest.mark.parametrize("row", ROWS, ids=[r.id for r in ROWS])
def test_bad_input(row: Row, tmp_path: Path, finished_bag: Path):
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    with _environment(row, cwd, finished_bag):
        argv = row.setup(cwd, finished_bag)
        before = _tree(cwd)
        t0 = time.monotonic()
        status, err = _call(argv, cwd / row.cwd, row.subprocess, row.seconds)
        elapsed = time.monotonic() - t0
        after = _tree(cwd)
    assert "Traceback" not in err, err
    assert status == 2, err
    errors = [ln for ln in err.splitlines() if "error:" in ln]
    assert len(errors) == 1 and errors[0].startswith("millctl: error: "), err
    assert err.rstrip().splitlines()[-1] == errors[0], err
    assert row.expect in errors[0], err
    if row.alone:
        assert err.strip() == errors[0], err
    assert after == before, "the run left something behind or changed the user's files"
    assert elapsed < row.seconds, elapsed


def test_a_unicode_scenario_path_in_a_c_locale(tmp_path):
    """LANG=C LC_ALL=C: a scenario path with non-ASCII letters runs (the C locale's UTF-8
    mode); with that mode off, its bytes are no text in the locale's ASCII: one error line,
    exit 2, nothing written (never a UnicodeEncodeError)."""
    name = "schéma_ü"
    (tmp_path / f"{name}.yaml").write_text(short_scenario(extra="duration_s: 0.05\n"))
    c_locale = {**os.environ, "LANG": "C", "LC_ALL": "C"}
    cmd = [MILLCTL, "run", f"{name}.yaml", "--mode", "offline", "--no-plots"]
    r = subprocess.run(cmd, cwd=tmp_path, env=c_locale, capture_output=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "bags" / name / "metadata.yaml").is_file()
    assert name.encode() in r.stdout and b"Traceback" not in r.stderr
    shutil.rmtree(tmp_path / "bags")
    r = subprocess.run(cmd, cwd=tmp_path, env={**c_locale, "PYTHONUTF8": "0"},
                       capture_output=True, timeout=120)
    err = r.stderr.decode("ascii")  # the message escapes what ASCII lacks
    assert r.returncode == 2 and r.stdout == b"", err
    assert err.strip().splitlines() == [err.strip()] and err.startswith(
        "millctl: error: the argument 'sch\\udcc3\\udca9ma_\\udcc3\\udcbc.yaml' is not text "
        "in this locale"), err
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"{name}.yaml"]
