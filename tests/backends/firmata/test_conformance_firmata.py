"""The firmata backend passes the backend conformance suite, against the StandardFirmata
emulator, for robot4 (analogue sensors, an encoder) and the wall follower (switches).

One emulator serves each robot's checks, one backend after another on the same port, as a
board whose port opening does not reset it. Real time: ``seconds`` is kept short.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from conftest import REPO, wait_until

from subsume.backends.base import Backend, RunContext
from subsume.backends.conformance import CHECKS, run_check
from subsume.backends.firmata.config import FirmataBackendConfig
from subsume.backends.firmata.emulator import FirmataEmulator
from subsume.backends.serial.emulator import emulator_arena
from subsume.core.files import load_arena, load_robot
from subsume.schema.robot import RobotConfig

ROBOTS = ("robot4", "wallfollower")


@pytest.fixture(scope="module", params=ROBOTS)
def robot_and_board(
    request: pytest.FixtureRequest,
) -> Iterator[tuple[RobotConfig, FirmataEmulator]]:
    path = REPO / "robots" / f"{request.param}.yaml"
    robot = load_robot(path)
    with FirmataEmulator(robot, load_arena(emulator_arena(robot, path, None)), seed=3) as emu:
        yield robot, emu
        assert emu.error is None, f"the emulator thread failed: {emu.error!r}"


@pytest.mark.parametrize("check", sorted(CHECKS))
def test_firmata_backend_conforms(
    robot_and_board: tuple[RobotConfig, FirmataEmulator], check: str
) -> None:
    robot, emu = robot_and_board

    def make() -> Backend:
        return FirmataBackendConfig().create(robot, RunContext(options={"port": emu.port}))

    before = len(emu.received_motors)
    run_check(check, make, robot, seconds=1.0)
    if check == "set_motors_is_applied":
        # The check's (0.5, -0.25) as the pins drive the wheels: 8-bit PWM duties, signed.
        assert (128 / 255, -64 / 255) in [m[1:] for m in emu.received_motors[before:]]
    # The board reads on its own thread: the host's stop may still be in the pty.
    wait_until(lambda: emu.wheels == (0.0, 0.0), what="the wheels stopped after the check")
