"""How the firmware backend puts readings on the emulated chip's pins and reads its motor pins."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest
from conftest import REPO

from subsume.api import build_backend
from subsume.backends.firmware import avr
from subsume.backends.firmware.avr import build_shim
from subsume.backends.firmware.wiring import MotorPins, Wiring, millivolts
from subsume.core.files import load_robot
from subsume.errors import BackendError

PORTB, PORTD, TCCR0A, OCR0B = 0x25, 0x2B, 0x44, 0x48


@pytest.mark.parametrize("vcc_mv", [5000, 3300])
def test_millivolts_convert_back_to_the_same_adc_counts(vcc_mv: int) -> None:
    # simavr's ADC: counts = mv * 1023 // AVcc. Every count must survive the round trip.
    for counts in range(1024):
        assert millivolts(counts, vcc_mv) * 1023 // vcc_mv == counts


def test_millivolts_clamp_to_the_adc_range() -> None:
    assert millivolts(-5, 5000) == 0
    assert millivolts(5000, 5000) == 5000


def _peek(registers: dict[int, int]) -> Callable[[int], int]:
    return lambda addr: registers.get(addr, 0)


# robot4's left motor: PWM on D5 (OC0B), direction on D7 (PD7) and D8 (PB0).
LEFT = MotorPins(("D", 5), (TCCR0A, 4, OCR0B), (("D", 7), ("B", 0)), reversed=False)


@pytest.mark.parametrize(
    ("portd", "portb", "power"),
    [
        (1 << 7, 0, 204 / 255),  # IN1 high, IN2 low: forward
        (0, 1, -204 / 255),  # IN1 low, IN2 high: reverse
        (0, 0, 0.0),  # both low: stop
        (1 << 7, 1, 0.0),  # both high: brake
    ],
)
def test_an_h_bridge_channel_reads_as_the_signed_pwm_duty(
    portd: int, portb: int, power: float
) -> None:
    registers = {PORTD: portd, PORTB: portb, TCCR0A: 0b10 << 4, OCR0B: 204}
    assert LEFT.power(_peek(registers)) == pytest.approx(power)


def test_a_pwm_pin_not_driven_by_its_timer_reads_as_its_level() -> None:
    # analogWrite(pin, 255) and (pin, 0) disconnect the timer and write the pin itself.
    full = {PORTD: (1 << 7) | (1 << 5), TCCR0A: 0, OCR0B: 17}
    assert LEFT.power(_peek(full)) == 1.0
    off = {PORTD: 1 << 7, TCCR0A: 0, OCR0B: 17}
    assert LEFT.power(_peek(off)) == 0.0


def test_a_motor_wired_the_other_way_round_turns_the_other_way() -> None:
    one_pin = MotorPins(("D", 5), (TCCR0A, 4, OCR0B), (("D", 7),), reversed=True)
    registers = {PORTD: 1 << 7, TCCR0A: 0b10 << 4, OCR0B: 255}
    assert one_pin.power(_peek(registers)) == -1.0
    assert one_pin.power(_peek({TCCR0A: 0b10 << 4, OCR0B: 255})) == 1.0


def test_robot4s_hardware_section_becomes_its_pin_wiring() -> None:
    wiring = Wiring.of(load_robot(REPO / "robots" / "robot4.yaml"))
    light, rng, encoder = wiring.sensors
    assert (light.board_input, light.channels) == ("analog", (0, 1, 2, 3))
    assert rng.channels == (4, 5)
    assert (encoder.board_input, encoder.pins, encoder.direction_pins) == (
        "counter",
        (("D", 2),),
        (("D", 4),),
    )
    assert wiring.left.direction == (("D", 7), ("B", 0))
    assert wiring.right.pwm == (TCCR0A, 6, 0x47)  # D6 is OC0A


def test_a_robot_without_hardware_is_refused_with_the_remedy() -> None:
    robot = load_robot(REPO / "robots" / "robot4.yaml")
    with pytest.raises(BackendError, match=r"no hardware: section.*docs/hardware.md"):
        Wiring.of(robot.model_copy(update={"hardware": None}))


def test_a_missing_firmware_names_the_file_and_how_to_build_it(tmp_path: Path) -> None:
    robot = load_robot(REPO / "robots" / "robot4.yaml")
    elf = tmp_path / "nowhere.elf"
    with pytest.raises(BackendError, match=r"nowhere\.elf does not exist.*make -C firmware"):
        build_backend(
            robot,
            backend="firmware",
            robot_file=REPO / "robots" / "robot4.yaml",
            options={"elf": elf},
        )


def test_a_missing_compiler_is_one_line_naming_what_to_install(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    with pytest.raises(BackendError, match=r"needs a C compiler .*apt-get install gcc simavr"):
        build_shim(tmp_path / "shim.so")


def test_missing_simavr_headers_are_one_line_naming_what_to_install(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(avr, "SIMAVR_INCLUDE", str(tmp_path / "nowhere"))
    monkeypatch.delenv("CC", raising=False)
    if avr.shutil.which("cc") is None and avr.shutil.which("gcc") is None:
        pytest.skip("no C compiler here: the compiler's message comes first")
    with pytest.raises(BackendError, match=r"needs simavr's headers .*libsimavr-dev"):
        build_shim(tmp_path / "shim.so")
