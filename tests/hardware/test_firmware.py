"""``subsume firmware``: a robot file's sketch folder, generated without a kind's name."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from conftest import REPO

from subsume.cli import main
from subsume.core.files import load_robot
from subsume.hardware.firmware import firmware_source, sketch_files

ROBOT4 = (REPO / "robots" / "robot4.yaml").read_text().replace("../sims/", f"{REPO}/sims/")


@pytest.mark.parametrize("robot", ["robot4", "wallfollower"])
def test_the_committed_firmware_is_what_the_robot_file_generates(robot: str) -> None:
    # firmware/ROBOT is built and flashed without Python: it must not drift from its file.
    files = sketch_files(
        load_robot(REPO / "robots" / f"{robot}.yaml"),
        name=robot,
        origin=f"robots/{robot}.yaml",
    )
    folder = REPO / "firmware" / robot
    for name, text in files.items():
        assert (folder / name).read_text() == text, (
            f"firmware/{robot}/{name} is stale: run make -C firmware generate"
        )


def test_the_command_writes_a_sketch_folder_named_for_its_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "board"
    assert main(["firmware", str(REPO / "robots" / "wallfollower.yaml"), "-o", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["Makefile", "board.ino", "robot_config.h"]
    assert (out / "board.ino").read_text() == firmware_source()
    assert "TARGET       = board\nBOARD_TAG    = uno\n" in (out / "Makefile").read_text()
    assert "manifest 89 bytes (hash bac5b4d6)" in capsys.readouterr().out


def test_a_bad_pin_exits_2_naming_its_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    robot = tmp_path / "robot.yaml"
    robot.write_text(ROBOT4.replace("encoder: {pins: [D2]", "encoder: {pins: [D12]"))
    assert main(["firmware", str(robot), "-o", str(tmp_path / "fw")]) == 2
    line = next(i for i, t in enumerate(robot.read_text().splitlines(), 1) if "[D12]" in t)
    err = capsys.readouterr().err.strip()
    assert re.fullmatch(
        rf"{re.escape(str(robot))}:{line}:\d+: hardware\.sensors\.encoder\.pins\.0: D12 cannot"
        r" raise an external interrupt.*",
        err,
    ), err
    assert not (tmp_path / "fw").exists()


def test_a_robot_file_without_hardware_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    robot = tmp_path / "robot.yaml"
    robot.write_text(ROBOT4[: ROBOT4.index("\n# The board and its wiring")] + "\n")
    assert main(["firmware", str(robot), "-o", str(tmp_path / "fw")]) == 2
    assert re.match(
        rf"{re.escape(str(robot))}:\d+:\d+: <root>: no hardware: section", capsys.readouterr().err
    )


def test_the_header_lays_out_each_kind_as_it_attaches(tmp_path: Path) -> None:
    # A DIR + PWM driver (one direction pin) on a reversed motor; a bumper; analogue ranges.
    text = (
        (REPO / "robots" / "wallfollower.yaml")
        .read_text()
        .replace(
            "left:  {pwm_pin: D5, direction_pins: [D7, D8]}",
            "left:  {pwm_pin: D5, direction_pins: [D7], reversed: true}",
        )
    )
    (tmp_path / "robot.yaml").write_text(text.replace("../sims/", f"{REPO}/sims/"))
    header = sketch_files(load_robot(tmp_path / "robot.yaml"), name="w")["robot_config.h"]
    assert "static const uint8_t SENSOR_PINS[] = {A0, A1, A2, 3, 4};" in header
    assert "{ATTACH_ANALOG, 2, 3, 0},  // range" in header
    assert "{ATTACH_DIGITAL, 0, 2, 3},  // bump" in header
    assert "#define COUNTER_COUNT 0" in header
    assert "MOTOR_LEFT = {5, 7, NO_PIN, true};" in header
    assert "MOTOR_RIGHT = {6, 9, 10, false};" in header


PRESSURE = """
from typing import ClassVar, Literal

import subsume


class PressureConfig(subsume.SensorConfig):
    kind: Literal["fw_test_pressure"]
    board_input: ClassVar[str | None] = "analog"


class Ticks16Config(subsume.SensorConfig):
    kind: Literal["fw_test_ticks16"]
    board_input: ClassVar[str | None] = "counter"

    def wire(self) -> subsume.WireFormat:
        return subsume.WireFormat("i16", 1, "ticks")


subsume.SENSOR_KINDS.register("fw_test_pressure")(PressureConfig)
subsume.SENSOR_KINDS.register("fw_test_ticks16")(Ticks16Config)
"""


def test_plug_in_kinds_with_a_board_input_join_the_firmware(tmp_path: Path) -> None:
    (tmp_path / "pressure.py").write_text(PRESSURE)
    text = (
        ROBOT4.replace("robot: robot4\n", "robot: robot4\nplugins: [pressure]\n")
        .replace(
            "  encoder: {kind: wheel_encoder",
            "  grip: {kind: fw_test_pressure}\n  encoder: {kind: wheel_encoder",
        )
        .replace("board: uno", "board: nano")
        .replace("    encoder: {pins", "    grip: {pins: [A6]}\n    encoder: {pins")
        .replace(
            "  encoder: {kind: wheel_encoder",
            "  idler: {kind: fw_test_ticks16}\n  encoder: {kind: wheel_encoder",
        )
        .replace("    encoder: {pins", "    idler: {pins: [D3]}\n    encoder: {pins")
    )
    (tmp_path / "robot.yaml").write_text(text)
    files = sketch_files(load_robot(tmp_path / "robot.yaml"), name="r")
    header = files["robot_config.h"]
    assert "SENSOR_PINS[] = {A0, A1, A2, A3, A4, A5, A6};" in header
    assert "{ATTACH_ANALOG, 2, 1, 6},  // grip: 1 x fw_test_pressure" in header
    # A 16-bit counter is counter 0 (D3, INT1); the wheel encoder counter 1 (D2, INT0).
    assert "{ATTACH_COUNTER, 2, 1, 0},  // idler: 1 x fw_test_ticks16, i16 ticks" in header
    assert "#define COUNTER_PINS {3, 2}\n#define COUNTER_DIR_PINS {NO_PIN, 4}" in header
    assert "BOARD_TAG    = nano\nBOARD_SUB    = atmega328\n" in files["Makefile"]
