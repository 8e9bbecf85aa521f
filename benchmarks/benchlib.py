"""Shared plumbing of the graph benchmarks: starting, timing and stopping node graphs.

`project_graph` runs the project's nodes as processes, as `millctl run --mode graph` does
(`mill_graph.graph.plan` and `start_processes`), except that the plant runs through
`project_run.py plant`, which puts a stopwatch on its samples; `project_composed` runs
`project_run.py composed` (`run_composed` of the same plan); `bare` runs `bare_graph.py`.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import yaml

from mill_graph import graph, rtsched
from mill_graph.graph import GraphError, plan, ros_env, start_processes, stop_processes
from mill_sim.scenario import load_scenario

__all__ = ["GraphError", "log", "project_graph", "project_composed", "project_manager", "bare",
           "busy_process", "short_scenario"]

HERE = Path(__file__).resolve().parent
BARE = HERE / "bare_graph.py"
PROJECT = HERE / "project_run.py"
BARE_ROLES = ("counter", "plant", "trajectory", "contour", "axis_x", "axis_y", "axis_z")


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _tail(path: Path, n: int = 5) -> str:
    try:
        return " | ".join(path.read_text(errors="replace").strip().splitlines()[-n:])
    except OSError:
        return ""


def _timing(path: Path, what: str) -> dict:
    if not path.is_file():
        raise GraphError(f"{what}: the plant wrote no timing")
    t = json.loads(path.read_text())
    t["ticks_per_s"] = t["ticks"] / (t["last_s"] - t["first_s"])
    return t


def _wait(procs: dict[str, subprocess.Popen], logs: dict[str, Path], finish: list[str],
          timeout_s: float, what: str, timing: Path | None = None) -> None:
    """Wait for the `finish` processes to exit 0 (and for `timing` to appear, 5 s at most);
    fail on any other exit; stop them all."""
    deadline = time.monotonic() + timeout_s
    timing_seen = None
    try:
        while any(procs[f].poll() is None for f in finish):
            if timing is not None and timing.is_file():
                # the plant's figures are in: give the finishing processes 3 s to drain
                # (a bare counter that missed a sample would otherwise never exit)
                timing_seen = timing_seen or time.monotonic()
                if time.monotonic() - timing_seen > 3.0:
                    log(f"{what}: {', '.join(finish)} did not finish; using the plant's "
                        "figures")
                    return
            for name, p in procs.items():
                rc = p.poll()
                if rc is not None and (name not in finish or rc != 0):
                    raise GraphError(f"{what}: {name} exited with status {rc}: "
                                     f"{_tail(logs[name])}")
            if time.monotonic() > deadline:
                raise GraphError(f"{what}: not done within {timeout_s:.0f} s")
            time.sleep(0.02)
        for f in finish:
            if procs[f].returncode != 0:
                raise GraphError(f"{what}: {f} exited with status {procs[f].returncode}: "
                                 f"{_tail(logs[f])}")
        end = time.monotonic() + 5.0
        while timing is not None and not timing.is_file() and time.monotonic() < end:
            time.sleep(0.02)
    finally:
        stop_processes(list(procs.values()))


def _popen(cmd: list[str], logfile: Path, env: dict[str, str]) -> subprocess.Popen:
    with open(logfile, "wb") as fh:
        return subprocess.Popen(cmd, env=env, stdout=fh, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL)


def project_graph(scn_arg: str, work: Path, domain: int, timeout_s: float,
                  realtime: bool = False) -> dict:
    """The project's nodes as processes (the plant through the timing wrapper).

    Returns the timing, with the plant's run figures (what `millctl run` puts in
    summary.json's `plant`) under "plant".
    """
    scn = load_scenario(scn_arg)
    stats = work / "plant_stats.json"
    nodes = plan(scn, work / "bag", realtime=realtime, stats_file=stats)
    plant = next(n for n in nodes if n.executable == "plant_sim")
    t0 = time.monotonic()
    with _scheduling(realtime) as scheduler:  # the processes inherit it, as in `millctl run`
        procs, logs = start_processes([n for n in nodes if n is not plant], work, domain)
        try:
            params = graph.write_params_file([plant], work / "plant_params.yaml")
            logs[plant.name] = work / f"{plant.name}.log"
            procs[plant.name] = _popen(
                [sys.executable, str(PROJECT), "plant", str(work / "timing.json"),
                 "--ros-args", "-r", f"__node:={plant.name}", "--params-file", str(params)],
                logs[plant.name], ros_env(domain))
        except BaseException:
            stop_processes(list(procs.values()))
            raise
    _wait(procs, logs, ["recorder"], timeout_s, "project graph", work / "timing.json")
    t = _timing(work / "timing.json", "project graph")
    t["wall_ticks_per_s"] = scn.n_ticks / (time.monotonic() - t0)
    t["plant"] = json.loads(stats.read_text()) if stats.is_file() else {}
    t["plant"]["scheduler"] = scheduler
    return t


def _scheduling(realtime: bool):
    """What `millctl run --realtime` gives a graph's processes (`graph.run_graph`): SCHED_FIFO
    at `rtsched.DEFAULT_PRIORITY` when permitted, inherited from the starting thread."""
    return rtsched.priority_of_this_thread(rtsched.DEFAULT_PRIORITY if realtime else 0)


def project_composed(scn_arg: str, work: Path, domain: int, timeout_s: float,
                     realtime: bool = False) -> dict:
    """The project's nodes in one process (`run_composed`); as `project_graph`."""
    t0 = time.monotonic()
    stats = work / "plant_stats.json"
    logs = {"composed": work / "composed.log"}
    with _scheduling(realtime) as scheduler:
        procs = {"composed": _popen([sys.executable, str(PROJECT), "composed",
                                     str(work / "timing.json"), scn_arg, str(work / "bag"),
                                     str(domain), *(["realtime"] if realtime else [])],
                                    logs["composed"], ros_env(domain))}
    _wait(procs, logs, ["composed"], timeout_s, "project composed")
    t = _timing(work / "timing.json", "project composed")
    t["wall_ticks_per_s"] = t["ticks"] / (time.monotonic() - t0)
    t["plant"] = json.loads(stats.read_text()) if stats.is_file() else {}
    t["plant"]["scheduler"] = scheduler
    return t


def project_manager(scn_arg: str, work: Path, domain: int, timeout_s: float,
                    realtime: bool = False, extra: tuple[str, ...] = ()) -> dict:
    """`millctl run --mode manager` (the manager node, recording in its own process; `extra`:
    more options, e.g. `--plant axis_driver --backend udp`); the manager's own figures
    (summary.json's `plant`: ticks, wall_s from tick 0 to the last acknowledgement,
    cpu_s_per_tick, deadline_misses, latency, and the backend's)."""
    t0 = time.monotonic()
    cmd = [sys.executable, "-m", "mill_cli.cli", "run", scn_arg, "--mode", "manager",
           "--out", str(work / "bag"), "--no-plots", "--json", "--domain-id", str(domain),
           *(["--realtime"] if realtime else []), *extra]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s, cwd=work)
    if p.returncode != 0:
        raise GraphError(f"project manager: status {p.returncode}: "
                         f"{p.stderr.strip().splitlines()[-1:]}")
    plant = json.loads(p.stdout)["plant"]
    # real time (1 kHz): the manager counts its late ticks itself, overslept slots included,
    # so its slots are its ticks (nothing is skipped as a timer skips)
    return {"ticks": plant["ticks"], "first_s": 0.0,
            "last_s": plant["ticks"] / 1000.0 if realtime else plant["wall_s"],
            "ticks_per_s": plant["ticks"] / plant["wall_s"],
            "wall_ticks_per_s": plant["ticks"] / (time.monotonic() - t0),
            "cpu_s_per_tick": plant["cpu_s_per_tick"], "plant": plant}


def busy_process() -> subprocess.Popen:
    """One process that keeps one core busy (the load of the real-time benchmarks)."""
    return subprocess.Popen([sys.executable, "-c", "while True: pass"],
                            stdin=subprocess.DEVNULL)


def bare(mode: str, n: int, work: Path, domain: int, timeout_s: float,
         raw: bool = False) -> dict:
    """`bare_graph.py` in `mode`'s process layout (`raw`: raw input subscriptions)."""
    roles = (BARE_ROLES if mode == "graph" else ("manager",) if mode == "manager"
             else ("composed",))
    env = ros_env(domain)
    result = work / "timing.json"
    procs, logs = {}, {}
    try:
        for r in roles:
            logs[r] = work / f"bare_{r}.log"
            procs[r] = _popen([sys.executable, str(BARE), r, "--ticks", str(n),
                               "--result", str(result), *(["--raw"] if raw else [])],
                              logs[r], env)
    except BaseException:
        stop_processes(list(procs.values()))
        raise
    finish = ["counter"] if mode == "graph" else [roles[0]]
    _wait(procs, logs, finish, timeout_s, f"baseline {mode}", result)
    return _timing(result, f"baseline {mode}")


def short_scenario(name: str, ticks: int, tmp: Path) -> str:
    """A copy of scenario `name` cut to `ticks` ticks (duration_s), as a YAML path."""
    scn = load_scenario(name)
    if any(str(k).startswith("duration") for k in yaml.safe_load(scn.text) or {}):
        raise ValueError(f"scenario {scn.name} sets its own duration")
    path = tmp / f"{scn.name}_{ticks}.yaml"
    path.write_text(scn.text.rstrip() + f"\nduration_s: {ticks / scn.rate_hz!r}\n")
    return str(path)
