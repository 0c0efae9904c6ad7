"""The firmata backend against the StandardFirmata emulator on a real pty, in real time.

Over a pty time is the wall clock's: every test waits for outcomes (with generous deadlines),
never for a time to pass.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from conftest import REPO, until, wait_until

from subsume.backends.base import RunContext
from subsume.backends.firmata.config import FirmataBackendConfig
from subsume.backends.firmata.emulator import FirmataEmulator
from subsume.backends.firmata.pins import standard_firmata
from subsume.backends.firmata.protocol import PinCaps
from subsume.cli import main
from subsume.core.files import load_arena, load_robot
from subsume.core.motor import MotorState
from subsume.core.observer import Observer
from subsume.core.session import Session
from subsume.errors import BackendError
from subsume.schema.arena import ArenaConfig
from subsume.schema.board import UNO
from subsume.schema.robot import RobotConfig

ROBOT4 = REPO / "robots" / "robot4.yaml"


@pytest.fixture(scope="module")
def robot4() -> RobotConfig:
    return load_robot(ROBOT4)


@pytest.fixture(scope="module")
def arena() -> ArenaConfig:
    return load_arena(REPO / "sims" / "arena.yaml")


@pytest.fixture
def board(robot4: RobotConfig, arena: ArenaConfig) -> Iterator[FirmataEmulator]:
    with FirmataEmulator(robot4, arena) as emu:
        yield emu


def _session(port: str, **kw: Any) -> Session:
    return Session(ROBOT4, backend="firmata", options={"port": port}, **kw)


class _Every(Observer):
    """Calls ``fn()`` after every control iteration."""

    def __init__(self, fn: Callable[[], None]) -> None:
        self.fn = fn

    def iteration(self, now: float, state: MotorState) -> None:
        self.fn()


def test_robot4_reaches_a_bulb_through_standard_firmata(board: FirmataEmulator) -> None:
    # Real time: robot4 finds its first bulb after 12-14 s of driving in simulation, so this
    # test takes about 15-40 s of wall clock (it ends at the first bulb; 120 s at most).
    def at_bulb() -> None:
        if board.lamps_reached >= 1:
            session.request_stop("bulb")

    session = _session(board.port, duration_s=120.0, observers=[_Every(at_bulb)])
    result = session.run_sync()
    assert board.lamps_reached >= 1, result.to_json()
    assert result.stopped_by == "bulb"
    link = result.backend["link"]
    assert link["encoder_edges"] > 0 and link["samples"] > 0
    wait_until(lambda: board.wheels == (0.0, 0.0), what="the motors stopped after the run")


def test_the_host_sets_every_pin_mode_and_asks_for_100_hz_sampling(board: FirmataEmulator) -> None:
    session = _session(board.port, duration_s=1.0)
    result = session.run_sync()
    assert result.stopped_by == "duration"
    assert board.sampling_ms == 10  # robot4's fastest rate is 20 Hz: 10 ms, the longest allowed
    assert board.pin_mode(5) == "pwm" and board.pin_mode(7) == "output"
    assert board.pin_mode(2) == "input" and board.pin_mode(4) == "pullup"
    # The host turns off the reports it reads when it closes (the board reads on its own
    # thread: wait for it).
    wait_until(lambda: board.analog_reported == set(), what="the analog reports off")
    assert result.backend["link"]["samples"] >= 2  # a first whole sample, then the run's


def test_the_sensors_read_what_the_board_measures(
    board: FirmataEmulator, robot4: RobotConfig
) -> None:
    seen: list[tuple[float, ...]] = []

    async def run() -> None:
        session = _session(board.port, duration_s=None)
        task = asyncio.ensure_future(session.run())
        light = session.runtime.bus["light"]
        await until(lambda: light.updates >= 3, what="light readings after the first")
        seen.append(light.value)
        session.request_stop()
        await task

    asyncio.run(run())
    # Each element is the robot file's conversion of a value the board sent on its channel.
    convert = robot4.sensors["light"].converter(robot4.body)
    for ch, value in enumerate(seen[0]):
        assert any(convert((raw,) * 4)[ch] == value for raw in board.analog_sent[ch]), ch


def test_a_pin_mode_the_board_lacks_is_refused_on_its_line_with_exit_2(
    robot4: RobotConfig, arena: ArenaConfig, capsys: pytest.CaptureFixture[str]
) -> None:
    pins = standard_firmata(UNO)
    pins[5] = PinCaps(5, {"input": 1, "pullup": 1, "output": 1})  # D5 without PWM
    with FirmataEmulator(robot4, arena, pins=pins) as emu:
        code = main(["run", str(ROBOT4), "--backend", "firmata", "--port", emu.port])
        assert emu.received_motors == []  # nothing moved
    err = capsys.readouterr().err
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"{ROBOT4}:") and ": hardware.motor.left.pwm_pin: " in lines[0]
    assert "D5 (Firmata pin 5: digital in/out) cannot be PWM" in lines[0]
    assert lines[0].endswith("wire it to one of those")
    assert "Traceback" not in err


def test_the_pty_closed_mid_run_stops_the_robot_and_ends_the_run_with_the_reason(
    board: FirmataEmulator,
) -> None:
    iterations = 0

    def unplug_after_a_while() -> None:
        nonlocal iterations
        iterations += 1
        if iterations == 20:
            board.unplug()

    session = _session(board.port, duration_s=60.0, observers=[_Every(unplug_after_a_while)])
    with pytest.raises(BackendError) as caught:
        session.run_sync()
    message = str(caught.value)
    assert f"the Firmata board on {board.port} is gone" in message
    assert "plugged in" in message
    assert board.unplugged.is_set() and board.wheels == (0.0, 0.0)
    assert session.backend.last_motors == (0.0, 0.0)
    assert session.runtime.event_counts.get("link_down") == 1


def test_a_missing_port_is_one_line_and_no_traceback(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["run", str(ROBOT4), "--backend", "firmata", "--port", "/dev/no-such-board"])
    err = capsys.readouterr().err
    assert code == 1
    assert err.count("\n") == 1 and "cannot open the Firmata board's port" in err
    assert "Traceback" not in err


def test_a_robot_without_a_hardware_section_is_a_usage_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = ROBOT4.read_text().split("\nhardware:")[0].replace("../sims/", f"{REPO}/sims/")
    robot = tmp_path / "bare.yaml"
    robot.write_text(text)
    code = main(["run", str(robot), "--backend", "firmata", "--port", "/dev/null"])
    err = capsys.readouterr().err
    assert code == 2 and "has no hardware: section" in err and "Traceback" not in err


def test_pin_report_lists_every_pin_against_standard_firmata_on_the_board(
    robot4: RobotConfig,
) -> None:
    rows = FirmataBackendConfig().pin_report(robot4, RunContext())
    assert all(r.ok for r in rows)
    by_pin = {r.pin: r for r in rows}
    assert by_pin["D5"].offered == "digital in/out, PWM" and "PWM" in by_pin["D5"].wanted
    assert by_pin["A0"].offered == "digital in/out, analog in A0"


def test_pin_report_asks_the_board_on_the_port_when_one_is_given(
    robot4: RobotConfig, arena: ArenaConfig
) -> None:
    pins = standard_firmata(UNO)
    pins[6] = PinCaps(6, {"input": 1, "output": 1})
    with FirmataEmulator(robot4, arena, pins=pins) as emu:
        rows = FirmataBackendConfig().pin_report(robot4, RunContext(options={"port": emu.port}))
    bad = [r for r in rows if not r.ok]
    assert [(r.pin, r.offered) for r in bad] == [("D6", "digital in/out")]


def test_emulate_firmata_prints_its_port_first(tmp_path: Path) -> None:
    import subprocess
    import sys

    proc = subprocess.Popen(
        [sys.executable, "-m", "subsume.cli", "emulate", str(ROBOT4), "--firmata"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO,
    )
    try:
        assert proc.stdout is not None
        first = proc.stdout.readline()
        assert first.startswith("port: /dev/pts/"), first
        assert Path(first.split(": ", 1)[1].strip()).exists()
    finally:
        proc.terminate()
        _, err = proc.communicate(timeout=30)
    assert proc.returncode == 0 and "firmata emulator stopped" in err


def test_the_wall_follower_reads_its_bumper_through_pull_up_inputs() -> None:
    robot_file = REPO / "robots" / "wallfollower.yaml"
    robot = load_robot(robot_file)
    with FirmataEmulator(robot, load_arena(REPO / "sims" / "maze.yaml")) as emu:
        session = Session(robot_file, backend="firmata", options={"port": emu.port}, duration_s=1.0)
        result = session.run_sync()
        assert result.stopped_by == "duration"
        assert emu.pin_mode(3) == "pullup" and emu.pin_mode(4) == "pullup"
        # An open switch reads HIGH through its pull-up: the bumper is not pressed.
        bump = session.runtime.bus["bump"]
        assert bump.updates >= 10 and bump.value == (0, 0)
        assert emu.received_motors, "the wall follower drove"
        wait_until(lambda: emu.wheels == (0.0, 0.0), what="the motors stopped after the run")


def test_a_closed_switch_pulls_its_pin_low_and_reads_as_pressed() -> None:
    robot_file = REPO / "robots" / "wallfollower.yaml"
    robot = load_robot(robot_file)
    with FirmataEmulator(robot, load_arena(REPO / "sims" / "maze.yaml")) as emu:
        sensed = emu.world.read_raw

        def left_switch_closed(name: str) -> tuple[int, ...]:
            return (1, 0) if name == "bump" else sensed(name)

        emu.world.read_raw = left_switch_closed  # type: ignore[method-assign]

        async def run() -> tuple[int, ...]:
            session = Session(robot_file, backend="firmata", options={"port": emu.port})
            task = asyncio.ensure_future(session.run())
            bump = session.runtime.bus["bump"]
            await until(lambda: bump.updates >= 2, what="bumper readings")
            value: tuple[int, ...] = bump.value
            session.request_stop()
            await task
            return value

        assert asyncio.run(run()) == (1, 0)


def test_a_board_that_hangs_ends_the_run_after_stale_after_s(board: FirmataEmulator) -> None:
    iterations = 0

    def hang_after_a_while() -> None:
        nonlocal iterations
        iterations += 1
        if iterations == 20:
            board.freeze()

    session = _session(board.port, duration_s=60.0, observers=[_Every(hang_after_a_while)])
    with pytest.raises(BackendError) as caught:
        session.run_sync()
    assert "no analog report for" in str(caught.value)
    assert session.runtime.event_counts.get("link_down") == 1
    assert session.backend.last_motors == (0.0, 0.0)


@pytest.mark.parametrize(
    "args",
    [
        [str(ROBOT4), "--firmata", "--drop-rate", "0.1"],
        [str(ROBOT4), "--baud", "9600"],
        [str(ROBOT4), "--config", "robots/wallfollower.yaml", "--firmata"],
    ],
)
def test_emulate_refuses_options_that_do_not_fit_in_one_line(
    args: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["emulate", *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("subsume: ")
