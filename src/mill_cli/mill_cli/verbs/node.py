"""`millctl node PKG EXE [args]`: start one node the way `ros2 run PKG EXE` does."""

from __future__ import annotations

import argparse
import os
import sys

ORDER = 40


def register(sub: argparse._SubParsersAction) -> None:
    nd = sub.add_parser("node", help="start one node as `ros2 run PKG EXE` would",
                        description="Resolve <prefix>/lib/PKG/EXE through the ament index "
                        "(as ros2run does) and run it with the remaining arguments, e.g. "
                        "`millctl node mill_control hinf_axis --ros-args -p axis:=y`. The node "
                        "gets the environment as it is: ROS_DOMAIN_ID, "
                        "ROS_AUTOMATIC_DISCOVERY_RANGE and ROS_STATIC_PEERS are the user's "
                        "(two hosts: SUBNET or static peers).")
    nd.add_argument("package")
    nd.add_argument("executable")
    nd.add_argument("node_args", nargs=argparse.REMAINDER,
                    help="arguments for the node, e.g. --ros-args -p axis:=x")
    nd.set_defaults(func=cmd_node)


def cmd_node(args: argparse.Namespace) -> int:
    """Replace this process by the node's executable, resolved through the ament index."""
    from mill_graph.ros_args import check_ros_args
    from mill_graph.rosenv import executable_path, ros_env

    exe = executable_path(args.package, args.executable)
    check_ros_args(args.node_args)
    argv = [str(exe), *args.node_args]
    sys.stdout.flush()
    os.execve(str(exe), argv, ros_env(discovery=None))  # the user's discovery settings
    return 0  # not reached
