"""A robot file's Raspberry Pi pins, checked against gpiozero's pin map of the board before
anything moves: each mistake is one located line and exit status 2, never a traceback."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import REPO

from subsume.cli import main

pytest.importorskip("gpiozero")

ROBOT4 = REPO / "robots" / "robot4.yaml"


def robot4_with(tmp_path: Path, *changes: tuple[str, str]) -> Path:
    text = ROBOT4.read_text().replace("../sims/", f"{REPO}/sims/")
    for old, new in changes:
        assert old in text, old
        text = text.replace(old, new, 1)
    path = tmp_path / "robot4.yaml"
    path.write_text(text)
    return path


def line_of(path: Path, needle: str) -> int:
    lines = path.read_text().splitlines()
    return next(i for i, line in enumerate(lines, start=1) if needle in line)


def refused(path: Path, capsys: pytest.CaptureFixture[str], *argv: str) -> list[str]:
    """Run ``subsume run PATH --backend gpio --mock-pins``; its one-line errors."""
    code = main(["run", str(path), "--backend", "gpio", "--mock-pins", *argv])
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err
    return err.strip().splitlines()


def located(line: str) -> tuple[int, str, str]:
    m = re.match(r"^(.+):(\d+):(\d+): (\S+): (.+)$", line)
    assert m, line
    return int(m.group(2)), m.group(4), m.group(5)


def test_a_pin_used_twice_is_refused_on_the_line_that_uses_it_again(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = robot4_with(tmp_path, ("backward: GPIO24", "backward: GPIO17"))
    (error,) = refused(path, capsys)
    line, field, message = located(error)
    assert line == line_of(path, "backward: GPIO17")
    assert field == "backends.0.motors.right.backward"
    assert message == "GPIO17 is already used by motors.left.forward (left motor forward, PWM)"


def test_a_sensor_pin_on_the_adcs_spi_bus_is_used_twice(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = robot4_with(tmp_path, ("pins: [[GPIO5, GPIO6]]", "pins: [[GPIO5, 9]]"))
    (error,) = refused(path, capsys)
    _line, field, message = located(error)
    assert field == "backends.0.sensors.encoder.pins.0.1"
    assert message.startswith("GPIO9 is already used by adc.spi_port (MCP3008 SPI0 MISO)")


def test_hardware_pwm_on_a_pin_without_a_pwm_channel_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = robot4_with(
        tmp_path,
        ("    board: pi4b\n", "    board: pi4b\n    pwm: hardware\n"),
        ("left:  {forward: GPIO17, backward: GPIO27", "left:  {forward: GPIO12, backward: GPIO4"),
        ("right: {forward: GPIO23, backward: GPIO24", "right: {forward: GPIO13, backward: GPIO19"),
    )
    (error,) = refused(path, capsys)
    line, field, message = located(error)
    assert line == line_of(path, "backward: GPIO4")
    assert field == "backends.0.motors.left.backward"
    assert "GPIO4 has no hardware PWM channel" in message
    assert "GPIO12, GPIO13, GPIO18, GPIO19" in message


def test_an_adc_channel_the_chip_does_not_have_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = robot4_with(tmp_path, ("channels: [4, 5]", "channels: [4, 8]"))
    (error,) = refused(path, capsys)
    line, field, message = located(error)
    assert line == line_of(path, "channels: [4, 8]")
    assert field == "backends.0.sensors.range.channels.1"
    assert message == "the MCP3008 has channels 0 to 7, not 8"


def test_a_power_pin_or_a_pin_off_the_header_is_not_a_gpio(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = robot4_with(
        tmp_path, ("enable: GPIO22}", "enable: BOARD6}"), ("enable: GPIO25}", "enable: GPIO77}")
    )
    first, second = (located(e) for e in refused(path, capsys))
    assert first[1:] == (
        "backends.0.motors.left.enable",
        "pin 'BOARD6' is GND (physical pin 6), not a GPIO pin: wire it to a GPIO",
    )
    assert second[1] == "backends.0.motors.right.enable"
    assert second[2].startswith("pin 'GPIO77' is not on the 4B's header")


def test_a_sensor_without_pins_and_a_device_that_cannot_read_it_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = robot4_with(
        tmp_path,
        ("      encoder: {device: rotary_encoder, pins: [[GPIO5, GPIO6]]}", ""),
        ("range: {device: adc, channels: [4, 5]}", "range: {device: button, pins: [5, 6]}"),
    )
    messages = [located(e)[1:] for e in refused(path, capsys)]
    assert ("backends.0.sensors", "sensor 'encoder' has no pins here: add sensors.encoder") in (
        messages
    )
    assert (
        "backends.0.sensors.range.device",
        "a button does not read sensor 'range' (kind rangefinder, raw unit adc)",
    ) in messages


def test_the_pins_are_refused_before_anything_moves(tmp_path: Path) -> None:
    from subsume.core.files import load_robot
    from subsume.core.session import build_backend
    from subsume.errors import ConfigError

    path = robot4_with(tmp_path, ("channels: [4, 5]", "channels: [4, 8]"))
    with pytest.raises(ConfigError):
        # Building the backend is where it stops: no pin factory, no world, no motor.
        build_backend(load_robot(path), backend="gpio", robot_file=path, options={"mock_pins": 1})


def test_check_pins_prints_what_the_file_asks_against_what_the_board_offers(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["check", str(ROBOT4), "--pins", "--backend", "gpio"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[1] == f"{ROBOT4}: pins of backend gpio:"
    assert not [line for line in out if "pins of backend firmata" in line]
    assert out[2].split() == ["pin", "wanted", "offered", "ok"]
    rows = [line.split("  ") for line in out[3:]]
    cells = [[c.strip() for c in row if c.strip()] for row in rows]
    assert cells[0] == [
        "GPIO11 (pin 23)",
        "MCP3008 SPI0 clock",
        "digital in/out, software PWM",
        "ok",
    ]
    assert [
        "GPIO17 (pin 11)",
        "left motor forward, PWM",
        "digital in/out, software PWM",
        "ok",
    ] in cells
    assert ["MCP3008 CH5", "range[1] analog", "analog in, 10-bit", "ok"] in cells
    assert len(cells) == 4 + 6 + 2 + 6  # SPI bus, motors, encoder, ADC channels


def test_check_pins_without_a_backend_shows_every_backend_with_pins(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["check", str(ROBOT4), "--pins"]) == 0
    heads = [line for line in capsys.readouterr().out.splitlines() if "pins of backend" in line]
    assert heads == [f"{ROBOT4}: pins of backend gpio:", f"{ROBOT4}: pins of backend firmata:"]


def test_check_pins_marks_what_the_board_cannot_do_and_fails(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = robot4_with(tmp_path, ("channels: [4, 5]", "channels: [4, 8]"))
    assert main(["check", str(path), "--pins", "--backend", "gpio"]) == 2
    captured = capsys.readouterr()
    assert "MCP3008 CH8" in captured.out
    row = next(line for line in captured.out.splitlines() if "MCP3008 CH8" in line)
    assert row.split()[-2:] == ["absent", "NO"]
    assert captured.err.strip() == f"{path}: backend gpio: 1 of 18 pins not offered"


def test_mock_pins_is_for_a_backend_with_pins(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", str(ROBOT4), "--mock-pins"]) == 2
    err = capsys.readouterr().err
    assert err.strip() == (
        "subsume: --mock-pins runs a board's pins in the simulator; backend 'sim' has none:"
        " add --backend gpio"
    )


def test_on_a_machine_without_gpio_pins_the_run_says_so_in_one_line(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["run", str(ROBOT4), "--backend", "gpio", "--duration", "1"]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("subsume: no GPIO pins here (")
    assert err.endswith(
        "run it on a Raspberry Pi, or try it on gpiozero's mock pins with --mock-pins"
    )


def test_loading_a_robot_with_a_gpio_section_does_not_import_gpiozero() -> None:
    code = (
        "import sys; from subsume.core.files import load_robot;"
        f" load_robot({str(ROBOT4)!r}); print('gpiozero' in sys.modules)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=REPO
    )
    assert out.stdout.strip() == "False"


def test_check_pins_of_a_robot_without_a_board_says_so(
    capsys: pytest.CaptureFixture[str],
) -> None:
    linefollower = REPO / "robots" / "linefollower.yaml"
    assert main(["check", str(linefollower), "--pins"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "subsume: backend 'sim' has no pins to show (check --pins)"


@pytest.mark.parametrize("command", ["run", "check"])
def test_a_robot_file_without_gpio_settings_is_told_where_to_add_them(
    command: str, capsys: pytest.CaptureFixture[str]
) -> None:
    linefollower = REPO / "robots" / "linefollower.yaml"
    argv = ["--mock-pins"] if command == "run" else ["--pins"]
    assert main([command, str(linefollower), "--backend", "gpio", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("subsume: robot 'linefollower' has no gpio settings: add a `- {type:")
