"""The serial backend passes the backend conformance suite, against the emulated firmware.

Protocol v2 carries any robot file, so the suite runs for robot4, the wall follower (its bump
switches travel as bits) and the line follower (seven line sensors, a sonar, odometry). One
emulator serves each robot's checks: the suite opens one backend after another on the same
port, so each check also exercises a fresh handshake with a board that is already configured.
The checks run in real time, so ``seconds`` is kept short.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from conftest import REPO

from subsume.backends.base import Backend
from subsume.backends.conformance import CHECKS, run_check
from subsume.config.files import load_arena, load_robot
from subsume.config.robot import RobotConfig

pytest.importorskip("serial_asyncio_fast")

ROBOTS = ("robot4", "wallfollower", "linefollower")


@pytest.fixture(scope="module", params=ROBOTS)
def robot_and_port(request: pytest.FixtureRequest) -> Iterator[tuple[RobotConfig, str]]:
    from subsume.backends.serial.emulator import Emulator, emulator_arena

    path = REPO / "robots" / f"{request.param}.yaml"
    robot = load_robot(path)
    with Emulator(robot, load_arena(emulator_arena(robot, path, None)), seed=3) as emu:
        yield robot, emu.port
        assert emu.error is None, f"the emulator thread failed: {emu.error!r}"


@pytest.mark.parametrize("check", sorted(CHECKS))
def test_serial_backend_conforms(robot_and_port: tuple[RobotConfig, str], check: str) -> None:
    from subsume.backends.serial.backend import SerialBackend

    robot, port = robot_and_port

    def make() -> Backend:
        return SerialBackend.from_config(robot, port=port, baud=None)

    run_check(check, make, robot, seconds=1.0)
