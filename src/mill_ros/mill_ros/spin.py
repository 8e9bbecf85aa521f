"""Running nodes: rclpy init, the executor, signals, and a node executable's main()."""

from __future__ import annotations

import faulthandler
import os
import signal
import sys
from collections.abc import Callable, Sequence
from typing import NoReturn

import rclpy
from rclpy.node import Node

from mill_ros.params import ParameterError

__all__ = ["make_executor", "run_nodes", "main_for", "exit_now", "stray_arguments",
           "RUNNER_PID_ENV", "STACK_SIGNAL", "TEARDOWN_LIMIT_S", "TEARDOWN_SIGNAL"]

RUNNER_PID_ENV = "MILL_RUNNER_PID"  # the graph runner's pid, in its nodes' environment
STACK_SIGNAL = signal.SIGUSR1  # a node prints its threads' stacks to stderr on this signal
# A node executable's DDS teardown, after its nodes have closed (machine safe, bag closed),
# is bounded: past TEARDOWN_LIMIT_S the node's stacks go to stderr (its log) and SIGALRM ends
# the process (the graph runner counts that as a stop). The teardown runs in C++ holding
# the GIL, so no Python timer could cut it short; the kernel's alarm needs no GIL.
TEARDOWN_LIMIT_S = 3.0
TEARDOWN_SIGNAL = signal.SIGALRM


def make_executor():
    """rclpy's EventsExecutor (several times the throughput of SingleThreadedExecutor here)."""
    from rclpy.experimental import EventsExecutor

    return EventsExecutor()


def run_nodes(factories: Sequence[Callable[[], Node]], until: Callable[[], bool] | None = None,
              args: Sequence[str] | None = None, teardown_limit_s: float | None = None) -> int:
    """Init rclpy, build the nodes, spin until shutdown (SIGINT/SIGTERM) or `until()`, run
    each node's `on_shutdown()`, then tear down DDS (`teardown_limit_s`: at most that long,
    then the process ends by TEARDOWN_SIGNAL; a node executable's bound, not millctl's).

    Returns the exit status: 0, or 2 after a one-line parameter/configuration error (an
    argument outside `--ros-args` among them: `-p axis:=y` without `--ros-args` would
    otherwise be ignored and the node run with its defaults).
    """
    stray = stray_arguments(args)
    if stray:
        print(f"{_exe_name()}: error: unexpected argument {stray[0]!r}: node arguments go "
              "after --ros-args (e.g. --ros-args -p axis:=y)", file=sys.stderr, flush=True)
        return 2
    rclpy.init(args=list(args) if args is not None else None,
               signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    nodes: list[Node] = []
    stop = {"flag": False}
    runner = os.environ.get(RUNNER_PID_ENV, "")  # set by the graph runner for its nodes

    def on_signal(signum, frame):
        stop["flag"] = True

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    # the graph runner asks a node that does not stop in time for its stacks (in its log)
    faulthandler.register(STACK_SIGNAL, all_threads=True)
    try:
        for f in factories:
            nodes.append(f())
    except (ParameterError, ValueError, FileNotFoundError) as exc:
        print(f"{_exe_name()}: error: {exc}", file=sys.stderr, flush=True)
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown()
        return 2
    executor = make_executor()
    for n in nodes:
        executor.add_node(n)
    try:
        spins = 0
        while not stop["flag"]:
            executor.spin_once(timeout_sec=0.05)
            spins += 1
            # a tick is about ten events: checking every eighth keeps the loop cheap
            if spins % 8 == 0 and until is not None and until():
                break
            if spins % 256 == 0 and not rclpy.ok():
                break
    finally:
        for n in nodes:
            closer = getattr(n, "on_shutdown", None)
            if closer is not None:
                closer()
        if runner and str(os.getppid()) != runner:
            # the runner died (its parent-death signal brought us here): the nodes have put
            # the machine safe and closed the bag; skip the slow DDS teardown, which can take
            # seconds on a loaded machine, so that no node outlives its runner by long
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(0)
        if teardown_limit_s is not None:
            _arm_teardown_guard(teardown_limit_s)
        for n in nodes:
            executor.remove_node(n)
            n.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown()
        if teardown_limit_s is not None:
            signal.setitimer(signal.ITIMER_REAL, 0.0)
            faulthandler.cancel_dump_traceback_later()
        faulthandler.unregister(STACK_SIGNAL)
        for s, h in old.items():
            signal.signal(s, h)
    return 0


def stray_arguments(args: Sequence[str] | None) -> list[str]:
    """The arguments of a node's command line (argv, the program first) that are not ROS
    arguments (outside `--ros-args ... [--]`)."""
    stray, in_ros = [], False
    for a in list(args or [])[1:]:
        if a == "--ros-args":
            in_ros = True
        elif a == "--" and in_ros:
            in_ros = False
        elif not in_ros:
            stray.append(a)
    return stray


def _arm_teardown_guard(limit_s: float) -> None:
    """Past `limit_s` (s): every thread's stack to stderr, then TEARDOWN_SIGNAL (its default
    action ends the process). Both act without the GIL: faulthandler's watchdog is a C thread."""
    faulthandler.dump_traceback_later(limit_s, exit=False)
    signal.signal(TEARDOWN_SIGNAL, signal.SIG_DFL)
    signal.setitimer(signal.ITIMER_REAL, limit_s + 0.2)  # after the stacks are written


def _exe_name() -> str:
    return os.path.basename(sys.argv[0]) if sys.argv and sys.argv[0] else "node"


def main_for(node_class: type, default_name: str) -> NoReturn:
    """The body of a node executable's main(): parse --ros-args, build, spin. The node is
    named `default_name` unless `-r __node:=NAME` renames it (rcl applies the remap), so
    params-file sections for NAME (and `/**:`) reach it as in any ROS 2 node."""
    args = sys.argv

    def factory() -> Node:
        return node_class(default_name)

    exit_now(run_nodes([factory], args=args, teardown_limit_s=TEARDOWN_LIMIT_S))


def exit_now(status: int) -> NoReturn:
    """End a node process once its nodes have closed and DDS is torn down, without the
    interpreter's finalization (module teardown, the C++ libraries' static destructors and
    thread joins): that took 0.2-0.5 s for one idle node and 2.5-4.5 s when the graph's
    seven nodes stopped together on a loaded machine, most of their stop time."""
    import ctypes

    sys.stdout.flush()
    sys.stderr.flush()
    ctypes.CDLL(None).fflush(None)  # the C libraries' stdio buffers (a log file is buffered)
    os._exit(status)
