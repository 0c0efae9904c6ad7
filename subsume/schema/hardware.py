"""The robot file's ``hardware:`` section: which board, and which pin each part is wired to.

Optional; with it, ``subsume firmware ROBOT -o DIR`` writes the robot's firmware. Each sensor
kind says how its elements attach to a board (``SensorConfig.board_input``), so nothing here
knows a kind by name:

- ``analog``: one ADC pin per element, sent raw, 0..1023 for 0..5 V (AVcc) in ``u16``
  (``u8``: the top 8 bits);
- ``digital``: one digital input per element, **active low** with the internal pull-up
  (a switch to ground: closed reads 1, open or unconnected reads 0), packed as ``bits``;
- ``counter``: one external-interrupt pin per element, counting rising edges, with an
  optional direction pin each (HIGH or unconnected counts up, LOW counts down), sent as the
  kind's 16- or 32-bit integer, wrapping.

Each motor has a PWM pin and one or two direction pins. Two (an L298-style H-bridge, IN1 and
IN2): forward is HIGH/LOW, reverse LOW/HIGH, stop LOW/LOW. One (a DIR + PWM driver): HIGH
forward, LOW reverse. The duty on the PWM pin is ``round(abs(power) * 255)`` for a power in
[-1, 1] (``|p| * 255 / 1000`` of the wire's -1000..1000). Every problem is located
(``FILE:LINE:COL: hardware.motor.left.pwm_pin: ...``); see :func:`hardware_problems`.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from typing import TYPE_CHECKING, Annotated, Any, Literal

from pydantic import BeforeValidator, Field

from subsume.schema.base import StrictModel
from subsume.schema.board import BOARDS, Board, BoardPin
from subsume.suggest import did_you_mean
from subsume.text import plural

if TYPE_CHECKING:
    from subsume.schema.robot import RobotConfig
    from subsume.schema.sensor import SensorConfig

__all__ = [
    "WIRE_ENCODINGS",
    "HardwareConfig",
    "MotorDriverPins",
    "MotorPins",
    "SensorPins",
    "hardware_problems",
]

Loc = tuple[str | int, ...]
#: Names, kinds, units and the firmware id travel in a board's manifest as short ASCII
#: strings of at most this many bytes (protocol v2).
MAX_NAME = 32
_PIN = re.compile(r"^[AD][0-9]{1,2}$")


def _pin_name(value: Any) -> Any:
    # 5 and "5" are D5; "a0" is A0. Anything else is left for the pattern to refuse.
    if isinstance(value, int) and not isinstance(value, bool):
        return f"D{value}"
    if isinstance(value, str):
        text = value.strip().upper()
        return f"D{text}" if text.isdigit() else text
    return value


Pin = Annotated[
    str,
    BeforeValidator(_pin_name),
    Field(pattern=_PIN.pattern, description="a board pin: D5 (or 5) digital, A0 analogue"),
]

#: The wire encodings each way of attaching can produce (see the module docstring).
WIRE_ENCODINGS: dict[str, tuple[str, ...]] = {
    "analog": ("u16", "u8"),
    "digital": ("bits",),
    "counter": ("i32", "u32", "i16", "u16"),
}


class SensorPins(StrictModel):
    """The board pins of one sensor, one per element in the sensor's element order."""

    pins: list[Pin] = Field(min_length=1, max_length=32, description="one pin per element")
    direction_pins: list[Pin] | None = Field(
        None,
        description=(
            "counter sensors only: a direction input per counter (HIGH or unconnected counts"
            " up, LOW counts down); null: every edge counts up"
        ),
    )


class MotorDriverPins(StrictModel):
    """One motor's driver inputs: the PWM (enable) pin and one or two direction pins."""

    pwm_pin: Pin = Field(description="duty |power| x 255 (L298 ENA/ENB)")
    direction_pins: list[Pin] = Field(
        min_length=1,
        max_length=2,
        description=(
            "two (L298 IN1, IN2): HIGH/LOW forward, LOW/HIGH reverse, LOW/LOW stop;"
            " one (DIR + PWM drivers): HIGH forward, LOW reverse"
        ),
    )
    reversed: bool = Field(False, description="the motor is wired the other way round")


class MotorPins(StrictModel):
    """The two drive motors' driver pins."""

    left: MotorDriverPins
    right: MotorDriverPins


class HardwareConfig(StrictModel):
    """A robot's board and wiring, for the generated firmware (``docs/hardware.md``)."""

    board: Literal["uno", "nano"] = Field(
        "uno", description="uno or nano (both ATmega328P, 16 MHz)"
    )
    sensors: dict[str, SensorPins] = Field(
        default_factory=dict, description="sensor name -> its pins; every sensor of the file"
    )
    motor: MotorPins

    @property
    def board_spec(self) -> Board:
        return BOARDS[self.board]


def hardware_problems(config: RobotConfig) -> list[tuple[Loc, str]]:
    """Every wiring problem of ``config.hardware`` with its field path (none without one).

    Checks that each sensor's name fits the manifest and that it is wired, by pins its kind
    can use (analogue, digital input, external interrupt), one per element; that the motor
    pins can do PWM and digital output; that every pin exists on the board, is free for use
    and is used once.
    """
    hw = config.hardware
    if hw is None:
        return []
    board = hw.board_spec
    problems: list[tuple[Loc, str]] = []
    used: dict[str, str] = {}

    def take(loc: Loc, name: str, need: str) -> None:
        problem = _pin_problem(board, name, need)
        if problem is None:
            first = used.setdefault(name, ".".join(str(p) for p in loc))
            if first != ".".join(str(p) for p in loc):
                problem = f"{name} is already used by {first}; each pin does one job"
        if problem is not None:
            problems.append((loc, problem))

    # Here, not at the top: robot files are read without importing any backend.

    for name, cfg in config.sensors.items():
        if len(name) > MAX_NAME:
            # The firmware's manifest carries each name: check it here, so that check refuses
            # what subsume firmware would, on its line.
            problems.append(
                (
                    ("sensors", name),
                    f"{len(name)} characters long; the board's manifest carries a sensor"
                    f" name of at most {MAX_NAME}, so shorten it",
                )
            )
        if name not in hw.sensors:
            problems.append(
                (
                    ("hardware", "sensors"),
                    f"sensor '{name}' ({cfg.kind}) has no pins; add"
                    f" '{name}: {{pins: [...]}}', one pin per element",
                )
            )
    for name, pins in hw.sensors.items():
        here: Loc = ("hardware", "sensors", name)
        sensor = config.sensors.get(name)
        if sensor is None:
            problems.append(
                (here, f"no sensor named '{name}' in sensors" + did_you_mean(name, config.sensors))
            )
            continue
        problems.extend(_sensor_problems(here, sensor, pins, take))
    for side in ("left", "right"):
        motor: MotorDriverPins = getattr(hw.motor, side)
        here = ("hardware", "motor", side)
        take((*here, "pwm_pin"), motor.pwm_pin, "pwm")
        for i, pin in enumerate(motor.direction_pins):
            take((*here, "direction_pins", i), pin, "output")
    return problems


def _sensor_problems(
    here: Loc, sensor: SensorConfig, pins: SensorPins, take: Any
) -> Iterator[tuple[Loc, str]]:
    attach = sensor.board_input
    if attach is None:
        yield (
            here,
            f"sensor kind '{sensor.kind}' has no board driver, so the generated firmware"
            " cannot read it; leave it out of the robot file for this board, or write the"
            " firmware yourself (docs/hardware.md)",
        )
        return
    encoding = sensor.wire().encoding
    if encoding not in WIRE_ENCODINGS[attach]:
        yield (
            here,
            f"sensor kind '{sensor.kind}' sends {encoding} on the wire, but a board's"
            f" {attach} input gives {' or '.join(WIRE_ENCODINGS[attach])}; its kind must change",
        )
        return
    elements = sensor.elements()
    if len(pins.pins) != elements:
        yield (
            (*here, "pins"),
            f"{plural(len(pins.pins), 'pin')} for {plural(elements, 'element')} of"
            f" '{sensor.kind}';"
            " give one pin per element, in element order",
        )
    if pins.direction_pins is not None:
        if attach != "counter":
            yield (
                (*here, "direction_pins"),
                f"only counter sensors take direction pins; '{sensor.kind}' is {attach}",
            )
        elif len(pins.direction_pins) != len(pins.pins):
            yield (
                (*here, "direction_pins"),
                f"{plural(len(pins.direction_pins), 'direction pin')} for"
                f" {plural(len(pins.pins), 'counter')};"
                " give one per counter",
            )
    for i, pin in enumerate(pins.pins):
        take((*here, "pins", i), pin, attach)
    if attach == "counter":
        for i, pin in enumerate(pins.direction_pins or ()):
            take((*here, "direction_pins", i), pin, "digital")


def _pin_problem(board: Board, name: str, need: str) -> str | None:
    """Why pin ``name`` cannot do ``need`` on ``board`` (None: it can)."""
    if not board.has(name):
        return f"no pin {name} on the {board.name} (its pins: {board.names()})"
    pin: BoardPin = board.pin(name)
    if pin.reserved is not None:
        return f"{name} is {pin.reserved} pin; the firmware talks to the host through it"
    if need == "analog" and pin.analog is None:
        return f"{name} is not an analogue input; the {board.name}'s are {board.names(analog=True)}"
    if need in ("digital", "output", "pwm", "counter") and not pin.digital:
        return f"{name} reaches the ADC only: it cannot be a digital pin"
    if need == "pwm" and pin.pwm is None:
        pwm = ", ".join(p.name for p in board.pins if p.pwm is not None)
        return f"{name} cannot do PWM; the {board.name}'s PWM pins are {pwm}"
    if need == "counter" and pin.interrupt is None:
        irq = ", ".join(p.name for p in board.pins if p.interrupt is not None)
        return f"{name} cannot raise an external interrupt; the {board.name}'s are {irq}"
    return None
