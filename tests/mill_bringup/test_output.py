"""Where runs write: the output-path rule, the destination lock, staging and its clean-up on
SIGTERM / SIGINT, stale staging directories and `recover` of a staged run (real files,
real processes)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from mill_bag.output import (
    OutputBusy,
    default_output,
    destination_lock,
    staged_output,
    stale_staged_runs,
)
from mill_bag.recovery import RecoverError, recover_destination
from mill_graph.rosenv import executable_path

from .conftest import short_scenario

MILLCTL = str(executable_path("mill_bringup", "millctl"))  # ament index, as ros2 run


@pytest.mark.parametrize(("scenario", "stem"), [
    ("/abs/path/evil", "evil"), ("../dir/name", "name"), ("circle.yaml", "circle"),
    ("a/b.yml", "b"), ("thesis_hinf", "thesis_hinf"), ("x.y.yaml", "x.y"),
])
def test_default_output_is_bags_stem_under_the_cwd(tmp_path, scenario, stem):
    assert default_output(scenario, tmp_path) == tmp_path / "bags" / stem


def test_a_scenario_file_without_suffix_is_read_never_replaced(tmp_path):
    """`millctl run ../dir/evil` (no .yaml): the bag goes to ./bags/evil, the file stays."""
    src = tmp_path / "dir" / "evil"
    src.parent.mkdir()
    src.write_text(short_scenario(extra="duration_s: 0.05\n"))
    before = src.read_bytes()
    cwd = tmp_path / "work"
    cwd.mkdir()
    r = subprocess.run([MILLCTL, "run", "../dir/evil", "--mode", "offline", "--no-plots"],
                       cwd=cwd, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert src.read_bytes() == before
    assert (cwd / "bags" / "evil" / "metadata.yaml").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dir", "work"]
    assert sorted(p.name for p in (cwd / "bags").iterdir()) == ["evil"]  # no lock, no stage


def test_the_lock_is_exclusive_and_released(tmp_path):
    final = tmp_path / "bags" / "run"
    with destination_lock(final):
        with pytest.raises(OutputBusy, match="another run is writing"), \
                destination_lock(final):
            pass
    with destination_lock(final):  # free again
        pass
    assert not (tmp_path / "bags" / ".run.lock").exists()


def test_two_runs_at_once_on_one_out_one_refuses(tmp_path):
    """Both start together: one writes the bag, the other refuses with one line."""
    scn = tmp_path / "s.yaml"
    scn.write_text(short_scenario(extra="duration_s: 2\n"))
    cmd = [MILLCTL, "run", str(scn), "--mode", "offline", "--no-plots", "--out", "same"]
    procs = [subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(2)]
    results = [(p.wait(120), p.stderr.read()) for p in procs]
    assert sorted(rc for rc, _ in results) == [0, 2], results
    err = next(e for rc, e in results if rc == 2)
    errors = [ln for ln in err.splitlines() if "error:" in ln]
    assert len(errors) == 1 and ("another run is writing" in errors[0]
                                 or "refusing to overwrite" in errors[0]), err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.yaml", "same"]


def _wait_for_stage(bags: Path, timeout_s: float = 60) -> Path:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        found = list(bags.glob(".*.tmp-*")) if bags.is_dir() else []
        if found:
            return found[0]
        time.sleep(0.02)
    raise AssertionError("no staging directory appeared")


@pytest.mark.parametrize(("mode", "sig"), [("offline", signal.SIGTERM),
                                           ("offline", signal.SIGINT),
                                           ("composed", signal.SIGTERM),
                                           ("composed", signal.SIGINT)],
                         ids=["offline-term", "offline-int", "composed-term", "composed-int"])
def test_interrupted_run_leaves_nothing(tmp_path, domain_id, mode, sig):
    """SIGTERM / SIGINT mid-run: exit status 130, the staging directory and the lock file
    removed, no bag, no traceback, a composed run's machine left safe (graph mode: the same
    clean-up, and its nodes follow their runner: test_killed)."""
    scn = tmp_path / "long.yaml"
    scn.write_text(short_scenario(extra="duration_s: 300\n"))  # 300k ticks
    p = subprocess.Popen([MILLCTL, "run", str(scn), "--mode", mode, "--no-plots",
                          "--domain-id", str(domain_id)],
                         cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    _wait_for_stage(tmp_path / "bags")
    seen = ""
    if mode == "composed":  # the machine enabled and sampling (or millctl ended: EOF)
        while (line := p.stderr.readline()) and "graph connected" not in line:
            seen += line
        seen += line
    time.sleep(0.3)
    p.send_signal(sig)
    assert p.wait(60) == 130, seen + p.stderr.read()
    err = seen + p.stderr.read()
    assert "interrupted" in err and "Traceback" not in err, err
    assert list((tmp_path / "bags").iterdir()) == []
    if mode == "composed":  # the plant's run figures (its log line) give the state it left
        line = next(ln for ln in err.splitlines() if "run figures: " in ln)
        safe = json.loads(line.split("run figures: ", 1)[1])["safe_state"]
        assert (safe["amplifiers_enabled"], safe["brake_engaged"]) == (False, True), line


def test_stale_stages_are_listed_reported_and_recovered(tmp_path):
    """A staging directory whose run is gone (as a SIGKILL leaves it) is listed by
    `recover --list`, reported by the next run of that name, and `recover` moves it into
    place, saying where; one whose run still holds the lock is not stale."""
    from mill_cli.runs import run_scenario

    scn = tmp_path / "s.yaml"
    scn.write_text(short_scenario(extra="duration_s: 0.05\n"))
    bags = tmp_path / "bags"
    run_scenario(str(scn), "offline", str(bags / "done"), plots=False)
    stage = bags / ".s.tmp-killed"
    stage.mkdir()
    (bags / "done").rename(stage / "s")  # a complete bag a killed millctl left staged
    (stage / "recorder.log").write_text("log\n")
    assert [s.stage for s in stale_staged_runs(bags)] == [stage]
    with destination_lock(bags / "s"):
        assert stale_staged_runs(bags) == []  # its run is alive
    r = subprocess.run([MILLCTL, "recover", "--list", str(bags)], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0 and ".s.tmp-killed" in r.stdout and "recover" in r.stdout

    notes: list[str] = []
    with pytest.raises(RuntimeError), staged_output(bags / "s", False, log=notes.append):
        raise RuntimeError("a failing run")
    assert any(".s.tmp-killed" in n for n in notes) and stage.is_dir()  # reported, kept

    rec = recover_destination(bags / "s")
    assert rec.path == bags / "s" and rec.staged_from == stage and rec.result is None
    assert (bags / "s" / "metadata.yaml").is_file()
    assert (bags / "s" / "run_files" / "recorder.log").read_text() == "log\n"
    assert not stage.exists() and stale_staged_runs(bags) == []
    with pytest.raises(RecoverError, match="nothing to recover"):
        recover_destination(bags / "s")
    with pytest.raises(RecoverError, match="no staged run"):
        recover_destination(bags / "other")


def test_recover_list_never_blocks_on_a_fifo_as_a_lock(tmp_path):
    """`.s.lock` a FIFO (opening it for writing without a reader blocks forever): `recover
    --list` ends at once and lists the staging directory beside it (no run can hold such a
    lock)."""
    bags = tmp_path / "bags"
    (bags / ".s.tmp-abcd1234").mkdir(parents=True)
    os.mkfifo(bags / ".s.lock")
    t0 = time.monotonic()
    r = subprocess.run([MILLCTL, "recover", "--list"], cwd=tmp_path, capture_output=True,
                       text=True, timeout=60)
    assert time.monotonic() - t0 < 30
    assert r.returncode == 0, r.stderr
    assert "stale: bags/.s.tmp-abcd1234 (no bag: safe to delete)" in r.stdout

