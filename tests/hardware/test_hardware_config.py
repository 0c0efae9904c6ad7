"""The robot file's ``hardware:`` section: every wiring mistake is one located problem."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from conftest import REPO

from subsume.core.files import load_robot
from subsume.errors import ConfigError
from subsume.schema.plugins import SENSOR_KINDS

ROBOT4 = (REPO / "robots" / "robot4.yaml").read_text().replace("../sims/", f"{REPO}/sims/")
LINEFOLLOWER = (REPO / "robots" / "linefollower.yaml").read_text()


def problems_of(tmp_path: Path, text: str) -> list[tuple[int, str, str]]:
    """``(line, field, message)`` of each problem of the robot file ``text``."""
    path = tmp_path / "robot.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_robot(path)
    out = []
    for problem in info.value.problems:
        m = re.match(r"^(.+):(\d+):(\d+): (\S+): (.+)$", problem)
        assert m and m.group(1) == str(path), problem
        out.append((int(m.group(2)), m.group(4), m.group(5)))
    return out


def line_of(text: str, needle: str, after: str = "") -> int:
    """The first line holding ``needle`` at or after the first line holding ``after``."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if after in line)
    return next(i for i in range(start, len(lines)) if needle in lines[i]) + 1


def test_the_project_robots_carry_todays_robot4_pins() -> None:
    robot4 = load_robot(REPO / "robots" / "robot4.yaml")
    hw = robot4.hardware
    assert hw is not None and hw.board == "uno"
    assert hw.sensors["light"].pins == ["A0", "A1", "A2", "A3"]
    assert hw.sensors["encoder"].pins == ["D2"] and hw.sensors["encoder"].direction_pins == ["D4"]
    assert (hw.motor.left.pwm_pin, hw.motor.left.direction_pins) == ("D5", ["D7", "D8"])
    assert (hw.motor.right.pwm_pin, hw.motor.right.direction_pins) == ("D6", ["D9", "D10"])
    assert load_robot(REPO / "robots" / "wallfollower.yaml").hardware is not None


def test_a_robot_without_hardware_dumps_as_before() -> None:
    # Trace digests hash the dump: a robot file with no hardware: must not change it.
    cfg = load_robot(REPO / "robots" / "robot4.yaml")
    assert "hardware" in cfg.model_dump()
    assert "hardware" not in cfg.model_copy(update={"hardware": None}).model_dump()


@pytest.mark.parametrize(
    ("old", "new", "needle", "field", "message"),
    [
        ("pwm_pin: D5", "pwm_pin: D4", "left:", "hardware.motor.left.pwm_pin", "cannot do PWM"),
        (
            "pins: [A4, A5]",
            "pins: [A4, D0]",
            "range: {pins",
            "hardware.sensors.range.pins.1",
            "serial link's RX",
        ),
        (
            "[A0, A1, A2, A3]",
            "[A0, A1, A2, D3]",
            "light: {pins",
            "hardware.sensors.light.pins.3",
            "not an analogue input",
        ),
        (
            "[A0, A1, A2, A3]",
            "[A0, A1, A2, A7]",
            "light: {pins",
            "hardware.sensors.light.pins.3",
            "no pin A7 on the uno",
        ),
        (
            "pins: [D2], direction_pins: [D4]",
            "pins: [D4]",
            "encoder: {pins",
            "hardware.sensors.encoder.pins.0",
            "cannot raise an external interrupt",
        ),
        (
            "[D9, D10]",
            "[D9, D7]",
            "right:",
            "hardware.motor.right.direction_pins.1",
            "D7 is already used by hardware.motor.left.direction_pins.0",
        ),
        (
            "[A0, A1, A2, A3]",
            "[A0, A1, A2]",
            "light: {pins",
            "hardware.sensors.light.pins",
            "3 pins for 4 elements",
        ),
        (
            "range: {pins: [A4, A5]}",
            "rnage: {pins: [A4, A5]}",
            "rnage:",
            "hardware.sensors.rnage",
            "did you mean 'range'",
        ),
        ("pwm_pin: D5", "pwm_pin: X5", "left:", "hardware.motor.left.pwm_pin", "pattern"),
    ],
)
def test_a_wiring_mistake_is_located_at_its_pin(
    tmp_path: Path, old: str, new: str, needle: str, field: str, message: str
) -> None:
    assert old in ROBOT4
    text = ROBOT4.replace(old, new, 1)
    problems = problems_of(tmp_path, text)
    assert (line_of(text, needle, after="hardware:"), field) in [(n, f) for n, f, _ in problems]
    assert any(message in m for _, f, m in problems if f == field), problems


def test_a_sensor_left_unwired_is_named(tmp_path: Path) -> None:
    text = ROBOT4.replace("    range: {pins: [A4, A5]}", "")
    [(line, field, message)] = problems_of(tmp_path, text)
    assert (line, field) == (line_of(text, "sensors:", after="hardware:"), "hardware.sensors")
    assert "sensor 'range' (rangefinder) has no pins" in message


def test_a_kind_without_a_board_driver_is_refused_where_hardware_names_it(tmp_path: Path) -> None:
    hardware = """
hardware:
  sensors:
    line: {pins: [A0, A1, A2, A3, A4, A5, D12]}
    sonar: {pins: [D11]}
    odometry: {pins: [D2, D3]}
  motor:
    left: {pwm_pin: D5, direction_pins: [D7, D8]}
    right: {pwm_pin: D6, direction_pins: [D9, D10]}
"""
    text = LINEFOLLOWER + hardware
    problems = problems_of(tmp_path, text)
    assert [(line, field) for line, field, _ in problems] == [
        (line_of(text, "line: {pins"), "hardware.sensors.line.pins.6"),
        (line_of(text, "sonar: {pins"), "hardware.sensors.sonar"),
    ]
    assert "D12 is not an analogue input" in problems[0][2]
    assert "sensor kind 'sonar' has no board driver" in problems[1][2]


def test_every_built_in_kind_says_how_it_attaches() -> None:
    attach = {name: SENSOR_KINDS.resolve(name).board_input for name in SENSOR_KINDS.available()}
    assert {
        k: v for k, v in attach.items() if k in {"light", "bump", "wheel_encoder", "sonar"}
    } == {
        "light": "analog",
        "bump": "digital",
        "wheel_encoder": "counter",
        "sonar": None,
    }
