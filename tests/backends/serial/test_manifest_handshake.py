"""Arm only on agreement: the host drives a device only when its manifest matches the robot file.

Each test plays the device with the emulator running a (possibly different) robot file, over a
real pty, as ``subsume emulate`` would.
"""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from conftest import REPO

from subsume.backends.serial.backend import SerialBackend
from subsume.backends.serial.emulator import Emulator, emulator_arena
from subsume.backends.serial.manifest import Manifest
from subsume.cli import main
from subsume.core.files import load_arena, load_robot
from subsume.core.runtime import make_bus
from subsume.errors import BackendError, UsageError
from subsume.schema.robot import RobotConfig

pytest.importorskip("serial_asyncio_fast")

WALL_FILE = REPO / "robots" / "wallfollower.yaml"
WALL = load_robot(WALL_FILE)
ROBOT4 = load_robot(REPO / "robots" / "robot4.yaml")


@pytest.fixture
def emulate() -> Iterator[Callable[..., Emulator]]:
    started: list[Emulator] = []

    def start(
        robot: RobotConfig,
        robot_file: Path = WALL_FILE,
        *,
        forge: Callable[[Manifest], Manifest] | None = None,
        **kwargs: Any,
    ) -> Emulator:
        arena = load_arena(emulator_arena(robot, robot_file, None))
        emu = Emulator(robot, arena, **kwargs)
        if forge is not None:  # a device that tells the host something else than it is
            emu.manifest = forge(emu.manifest)
        started.append(emu.start())
        return emu

    yield start
    for emu in started:
        emu.stop()
        assert emu.error is None, f"the emulator thread failed: {emu.error!r}"


def kind_with_a_newline(manifest: Manifest) -> Manifest:
    """The range sensor's kind, as the device names it, tries to add a line of its own."""
    range_, bump = manifest.sensors
    forged = dataclasses.replace(range_, kind="lidar\n  sensor 'bump': agrees")
    return dataclasses.replace(manifest, sensors=(forged, bump))


def two_rangefinders() -> RobotConfig:
    """The wall follower with one rangefinder fewer: a board wired for another robot."""
    data = WALL.model_dump(mode="json")
    data["sensors"]["range"]["count"] = 2
    data["sensors"]["range"]["angles_deg"] = data["sensors"]["range"]["angles_deg"][:2]
    return RobotConfig.model_validate(data)


async def _open(robot: RobotConfig, port: str) -> SerialBackend:
    backend = SerialBackend(robot, port)
    backend.attach(make_bus(robot))
    await backend.open()
    return backend


@pytest.mark.asyncio
async def test_the_wall_follower_with_its_bump_switches_runs_over_the_link(
    emulate: Callable[..., Emulator],
) -> None:
    emu = emulate(WALL)
    backend = await _open(WALL, emu.port)
    try:
        assert backend.manifest == emu.manifest
        assert backend.bus is not None
        assert backend.bus["bump"].value in {(a, b) for a in (False, True) for b in (False, True)}
        assert len(backend.bus["range"].value) == 3
    finally:
        await backend.close()


@pytest.mark.asyncio
async def test_a_device_that_differs_from_the_file_is_refused_with_one_line_per_difference(
    emulate: Callable[..., Emulator],
) -> None:
    emu = emulate(two_rangefinders())
    with pytest.raises(BackendError) as caught:
        await _open(WALL, emu.port)
    message = str(caught.value)
    assert message.splitlines()[1:] == [
        "  sensor 'range': file has 3 rangefinders, device reports 2"
    ]
    assert "not driving it" in message
    # Refused before CONFIG: the board was never configured, never commanded.
    assert not emu.configured and emu.counters["motor_frames"] == 0


@pytest.mark.asyncio
async def test_device_text_in_the_refusal_is_escaped_and_forges_no_line(
    emulate: Callable[..., Emulator],
) -> None:
    emu = emulate(WALL, forge=kind_with_a_newline)
    with pytest.raises(BackendError) as refused:
        await _open(WALL, emu.port)
    assert str(refused.value).splitlines()[1:] == [
        "  sensor 'range': file has kind rangefinder, device reports"
        " lidar\\n  sensor \\'bump\\': agrees"
    ]
    assert not emu.configured and emu.counters["motor_frames"] == 0


def test_check_device_prints_the_manifest_and_agreement(
    emulate: Callable[..., Emulator], capsys: pytest.CaptureFixture[str]
) -> None:
    emu = emulate(WALL)
    assert main(["check", str(WALL_FILE), "--device", emu.port]) == 0
    out = capsys.readouterr().out
    assert f"device {emu.port}: protocol v2, firmware 'wallfollower' 2.0" in out
    assert f"device {emu.port}: sensor 'bump': 2 x bump, bits" in out
    assert "manifest agrees with robot 'wallfollower'" in out
    assert not emu.configured and emu.counters["motor_frames"] == 0  # nothing driven


def test_check_device_names_each_difference_and_fails(
    emulate: Callable[..., Emulator], capsys: pytest.CaptureFixture[str]
) -> None:
    emu = emulate(two_rangefinders())
    assert main(["check", str(WALL_FILE), "--device", emu.port]) == 2
    captured = capsys.readouterr()
    assert "differs in 1 way(s)" in captured.out
    assert captured.err.splitlines() == [
        f"{WALL_FILE}: device: sensor 'range': file has 3 rangefinders, device reports 2"
    ]


def test_check_device_shows_device_text_escaped(
    emulate: Callable[..., Emulator], capsys: pytest.CaptureFixture[str]
) -> None:
    emu = emulate(WALL, forge=kind_with_a_newline)
    assert main(["check", str(WALL_FILE), "--device", emu.port]) == 2
    captured = capsys.readouterr()
    assert f"device {emu.port}: sensor 'range': 3 x lidar\\n  sensor \\'bump\\': agrees" in (
        captured.out
    )
    assert captured.err.splitlines() == [
        f"{WALL_FILE}: device: sensor 'range': file has kind rangefinder, device reports"
        " lidar\\n  sensor \\'bump\\': agrees"
    ]


def test_check_device_on_a_silent_port_is_one_line_and_exit_2(
    capsys: pytest.CaptureFixture[str],
) -> None:
    master, slave = os.openpty()
    try:
        code = main(["check", str(WALL_FILE), "--device", os.ttyname(slave)])
    finally:
        os.close(master)
        os.close(slave)
    err = capsys.readouterr().err
    assert code != 0 and "no HELLO from" in err and "Traceback" not in err


def test_the_arena_comes_from_the_robot_file_and_a_serial_robot_needs_arena(
    tmp_path: Path,
) -> None:
    assert emulator_arena(WALL, WALL_FILE, None) == WALL_FILE.parent / "../sims/maze.yaml"
    data = WALL.model_dump(mode="json")
    data["backend"] = {"type": "serial"}
    with pytest.raises(UsageError, match="give --arena FILE"):
        emulator_arena(RobotConfig.model_validate(data), tmp_path / "r.yaml", None)


def test_subsume_emulate_without_a_robot_file_elsewhere_says_what_to_give(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["emulate"]) == 2
    assert "give ROBOT" in capsys.readouterr().err


@pytest.mark.parametrize("robot", ["wallfollower", "linefollower"])
def test_subsume_emulate_serves_any_robot_from_any_directory(tmp_path: Path, robot: str) -> None:
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "subsume.cli",
            "emulate",
            "--config",
            str(REPO / "robots" / f"{robot}.yaml"),
        ],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert line.startswith("port: /dev/"), proc.stderr.read() if proc.stderr else ""
        port = line.split(": ", 1)[1].strip()
        assert main(["check", str(REPO / "robots" / f"{robot}.yaml"), "--device", port]) == 0
    finally:
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
