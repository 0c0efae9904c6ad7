"""``subsume ros2-sim ROBOT``: the simulator as a ROS 2 robot (docs/ros2.md).

Listed in :data:`subsume.cli.COMMAND_MODULES`; rclpy is imported only when the command runs.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from subsume.argtypes import number

__all__ = ["add_parsers", "cmd_ros2_sim"]

_speed = number(float, gt=0, le=1000)
_seconds = number(float, gt=0, le=1e9)


def add_parsers(subparsers: Any) -> None:
    """Register ``ros2-sim``."""
    p = subparsers.add_parser(
        "ros2-sim",
        help="run the simulator as a ROS 2 robot: sensors on topics, driven from cmd_vel",
        description=(
            "Simulate ROBOT in ARENA and put it on ROS 2 as a robot would be: every sensor on"
            " its topic in the namespace, driven by the command topic, its time on /clock."
            " Then 'subsume run ROBOT --backend ros2' drives it (docs/ros2.md). Prints what"
            " happens in the world (a bulb reached) as JSON lines."
        ),
    )
    p.add_argument("robot", type=Path, metavar="ROBOT", help="robot file")
    p.add_argument(
        "--arena", type=Path, metavar="ARENA", help="arena file (default: the robot file's own)"
    )
    p.add_argument("--seed", type=int, default=0, metavar="N", help="the world's seed (default 0)")
    p.add_argument("--namespace", metavar="NS", help="ROS 2 namespace (default: the robot's name)")
    p.add_argument(
        "--speed",
        type=_speed,
        default=1.0,
        metavar="X",
        help="times real time (default 1); a robot on use_sim_time follows /clock",
    )
    p.add_argument(
        "--duration",
        type=_seconds,
        default=None,
        metavar="SECONDS",
        help="stop after this many simulated seconds (default: until Ctrl-C or SIGTERM)",
    )
    p.set_defaults(func=cmd_ros2_sim)


def cmd_ros2_sim(args: argparse.Namespace) -> int:
    from subsume.backends.ros2.config import Ros2BackendConfig
    from subsume.backends.ros2.topics import robot_topics
    from subsume.core.backend import SteppedBackend
    from subsume.core.files import check_named_files, load_robot
    from subsume.core.session import backend_config, build_backend
    from subsume.schema.backend import RunContext

    robot = load_robot(args.robot)
    check_named_files(robot, args.robot, given={"arena"} if args.arena else set())
    settings = backend_config(robot, "ros2")
    assert isinstance(settings, Ros2BackendConfig)
    context = RunContext(
        seed=args.seed, robot_file=args.robot, options={"namespace": args.namespace}
    )
    topics = robot_topics(robot, settings, context)
    world = build_backend(
        robot, backend="sim", seed=args.seed, robot_file=args.robot, options={"arena": args.arena}
    )
    assert isinstance(world, SteppedBackend)
    from subsume.backends.ros2.sim import SimulatedRobot

    duration = None if args.duration is None or math.isinf(args.duration) else args.duration
    return SimulatedRobot(robot, topics, world, speed=args.speed).run_sync(duration)
