"""Running nodes: rclpy init, the executor, signals, and a node executable's main()."""

from __future__ import annotations

import os
import signal
import sys
import threading
from collections.abc import Callable, Sequence

import rclpy
from rclpy.node import Node

from mill_ros.params import ParameterError

__all__ = ["make_executor", "run_nodes", "main_for", "RUNNER_PID_ENV"]

RUNNER_PID_ENV = "MILL_RUNNER_PID"  # the graph runner's pid, in its nodes' environment
# The DDS teardown after the nodes have closed (machine safe, bag closed) is bounded: it
# occasionally hung past the runner's 10 s stop timeout, which then SIGKILLed the node.
TEARDOWN_LIMIT_S = 3.0


def make_executor():
    """rclpy's EventsExecutor (several times the throughput of SingleThreadedExecutor here)."""
    from rclpy.experimental import EventsExecutor

    return EventsExecutor()


def run_nodes(factories: Sequence[Callable[[], Node]], until: Callable[[], bool] | None = None,
              args: Sequence[str] | None = None) -> int:
    """Init rclpy, build the nodes, spin until shutdown (SIGINT/SIGTERM) or `until()`.

    Returns the exit status: 0, or 2 after a one-line parameter/configuration error.
    """
    rclpy.init(args=list(args) if args is not None else None,
               signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    nodes: list[Node] = []
    stop = {"flag": False}
    runner = os.environ.get(RUNNER_PID_ENV, "")  # set by the graph runner for its nodes

    def on_signal(signum, frame):
        stop["flag"] = True

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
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
        guard = threading.Timer(TEARDOWN_LIMIT_S, _exit_without_teardown)
        guard.daemon = True
        guard.start()
        for n in nodes:
            executor.remove_node(n)
            n.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown()
        guard.cancel()
        for s, h in old.items():
            signal.signal(s, h)
    return 0


def _exit_without_teardown() -> None:
    """The teardown guard: the nodes have closed; end the process without the rest of it."""
    print(f"{_exe_name()}: DDS teardown took over {TEARDOWN_LIMIT_S:g} s; exiting without it",
          file=sys.stderr, flush=True)
    sys.stdout.flush()
    os._exit(0)


def _exe_name() -> str:
    return os.path.basename(sys.argv[0]) if sys.argv and sys.argv[0] else "node"


def main_for(node_class: type, default_name: str) -> int:
    """The body of a node executable's main(): parse --ros-args, build, spin. The node is
    named `default_name` unless `-r __node:=NAME` renames it (rcl applies the remap), so
    params-file sections for NAME (and `/**:`) reach it as in any ROS 2 node."""
    args = sys.argv

    def factory() -> Node:
        return node_class(default_name)

    return run_nodes([factory], args=args)
