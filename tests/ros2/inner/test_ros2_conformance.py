"""The ros2 backend passes the backend conformance suite, against ``subsume ros2-sim``.

The simulated ROS 2 robot (another process, real time) publishes what the pymunk world
measures, so every kind arrives with real values: robot4 (light, rangefinders, its encoder),
the wall follower (bump switches, sonar) and the line follower (a line row, odometry). The
checks run in real time, so ``seconds`` is kept short.
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from subsume.backends.base import Backend
from subsume.backends.conformance import CHECKS, run_check
from subsume.core.files import load_robot
from subsume.core.session import build_backend
from subsume.schema.robot import RobotConfig

REPO = Path(__file__).resolve().parents[3]
ROBOTS = ("robot4", "wallfollower", "linefollower")


@pytest.fixture(scope="module", params=ROBOTS)
def robot_on_ros2(request: pytest.FixtureRequest) -> Iterator[tuple[str, RobotConfig]]:
    path = REPO / "robots" / f"{request.param}.yaml"
    namespace = f"conformance_{request.param}"
    sim = subprocess.Popen(
        [sys.executable, "-m", "subsume.cli", "ros2-sim", str(path), "--namespace", namespace],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    assert sim.stdout is not None
    try:
        # Its first line says its topics are up: a loaded machine takes seconds to get there.
        first = sim.stdout.readline()
        assert '"kind": "ready"' in first, f"ros2-sim did not start: {first!r}"
        yield namespace, load_robot(path)
    finally:
        sim.terminate()
        sim.communicate(timeout=30)


@pytest.mark.parametrize("check", sorted(CHECKS))
def test_ros2_backend_conforms(robot_on_ros2: tuple[str, RobotConfig], check: str) -> None:
    namespace, robot = robot_on_ros2

    def make() -> Backend:
        return build_backend(robot, backend="ros2", options={"namespace": namespace})

    run_check(check, make, robot, seconds=1.0)
