"""The serial backend passes the backend conformance suite, against the emulated firmware.

Protocol v2 carries any robot file, so the suite runs for robot4, the wall follower (its bump
switches travel as bits) and the line follower (seven line sensors, a sonar, odometry). One
emulator serves each robot's checks: the suite opens one backend after another on the same
port, so each check also exercises a fresh handshake with a board that is already configured.
The checks run in real time, so ``seconds`` is kept short.

The suite checks what the backend says it did (``last_motors``); these tests also check what
the board received: the check's command as a MOTOR frame, and a stop frame last.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import TYPE_CHECKING

import pytest
from conftest import REPO, wait_until

from subsume.backends.base import Backend
from subsume.backends.conformance import CHECKS, run_check
from subsume.core.files import load_arena, load_robot
from subsume.schema.robot import RobotConfig

if TYPE_CHECKING:
    from subsume.backends.serial.emulator import Emulator

pytest.importorskip("serial_asyncio_fast")

ROBOTS = ("robot4", "wallfollower", "linefollower")


#: The command each check gives, as the board must receive it (None: the behaviours').
COMMANDED: dict[str, tuple[float, float] | None] = {
    "publishes_every_sensor_at_its_rate": (0.3, 0.3),
    "readings_have_the_declared_shape": (0.3, 0.3),
    "timestamps_increase": (0.3, 0.3),
    "close_stops_the_motors_and_is_idempotent": (0.3, 0.3),
    "set_motors_is_applied": (0.5, -0.25),
    "a_runtime_episode_ends_with_the_motors_stopped": None,
}
STOP = (0.0, 0.0)


@pytest.fixture(scope="module", params=ROBOTS)
def robot_and_emulator(request: pytest.FixtureRequest) -> Iterator[tuple[RobotConfig, Emulator]]:
    from subsume.backends.serial.emulator import Emulator, emulator_arena

    path = REPO / "robots" / f"{request.param}.yaml"
    robot = load_robot(path)
    with Emulator(robot, load_arena(emulator_arena(robot, path, None)), seed=3) as emu:
        yield robot, emu
        assert emu.error is None, f"the emulator thread failed: {emu.error!r}"


def test_the_suite_covers_every_check() -> None:
    assert set(COMMANDED) == set(CHECKS)


@pytest.mark.parametrize("check", sorted(CHECKS))
def test_serial_backend_conforms(
    robot_and_emulator: tuple[RobotConfig, Emulator], check: str
) -> None:
    from subsume.backends.serial.backend import SerialBackend

    robot, emu = robot_and_emulator
    before, handled = len(emu.motors()), emu.counters["motor_frames"]

    def make() -> Backend:
        return SerialBackend.from_config(robot, port=emu.port, baud=None)

    seconds = 1.0
    run_check(check, make, robot, seconds=seconds)
    # The board reads on its own thread: the host's last frame may still be in the pty.
    wait_until(
        lambda: len(emu.motors()) > before and emu.motors()[-1][1:] == STOP,
        what="a stop frame as the board's last MOTOR frame",
    )
    received = [m[1:] for m in emu.motors()[before:]]
    moves = [m for m in received if m != STOP]
    want = COMMANDED[check]
    if want is not None:
        assert want in moves, f"the board never received {want}: {received[:10]}"
    else:
        # One MOTOR frame per control iteration at least, and the behaviours drove.
        assert len(received) >= round(seconds * robot.motor.rate_hz)
        assert moves, "the behaviours' commands never reached the board"
    assert emu.counters["motor_frames"] - handled == len(received)  # each one acted on
    assert emu.motor == (0, 0)
