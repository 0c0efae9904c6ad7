"""What a robot file asks of a StandardFirmata board's pins, and whether a board can do it.

The wiring is the robot file's ``hardware:`` section, the same one the generated firmware is
built from (``docs/hardware.md``): a board wired for one runs StandardFirmata unchanged. Each
pin it names becomes a :class:`PinNeed` with the Firmata pin mode the host will set:

- analogue sensors (light, rangefinder, line): ``analog``; the reading is the 10-bit value
  StandardFirmata reports, the raw ADC count the simulator and the generated firmware use;
- switches (bump): ``pullup``, active low as in the generated firmware (closed reads 1);
- counters (wheel encoders): ``input``; StandardFirmata has no counter, so the host counts
  the rising edges of the pin's digital reports; a direction pin is ``pullup`` (unconnected or
  HIGH counts up, LOW counts down);
- motors: the PWM pin ``pwm`` (duty ``round(|power| * 255)``), direction pins ``output``.

>>> from subsume.schema.board import UNO
>>> caps = standard_firmata(UNO)
>>> caps[5].describe(), caps[14].describe(), caps[0].describe()
('digital in/out, PWM', 'digital in/out, analog in A0', 'no modes')
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from subsume.backends.firmata.protocol import PinCaps
from subsume.errors import UsageError

if TYPE_CHECKING:
    from subsume.schema.backend import PinRow
    from subsume.schema.board import Board
    from subsume.schema.hardware import MotorDriverPins
    from subsume.schema.robot import RobotConfig

__all__ = [
    "MotorPlan",
    "PinNeed",
    "SensorPlan",
    "Wiring",
    "mode_problems",
    "pin_rows",
    "standard_firmata",
]

Loc = tuple[str | int, ...]

#: The Firmata mode each way a sensor attaches takes (``SensorConfig.board_input``).
_SENSOR_MODE = {"analog": "analog", "digital": "pullup", "counter": "input"}
_MODE_WORDS = {
    "analog": "analog input",
    "pullup": "digital input with pull-up",
    "input": "digital input",
    "output": "digital output",
    "pwm": "PWM",
}


@dataclass(frozen=True, slots=True)
class PinNeed:
    """One pin the robot file uses, the Firmata mode it needs and where the file says so."""

    loc: Loc
    name: str  #: as the robot file writes it ("D5", "A0")
    number: int  #: the Firmata pin number (the Arduino core's: A0 is 14 on an Uno)
    mode: str  #: a key of :data:`~subsume.backends.firmata.protocol.MODES`
    what: str  #: what for, for a person ("left motor PWM")


@dataclass(frozen=True, slots=True)
class SensorPlan:
    """One sensor's pins in element order, as Firmata pin numbers."""

    name: str
    board_input: str
    pins: tuple[int, ...]
    direction_pins: tuple[int, ...] | None


@dataclass(frozen=True, slots=True)
class MotorPlan:
    """One motor driver's pins as Firmata pin numbers."""

    pwm: int
    direction: tuple[int, ...]
    reversed: bool

    def levels(self, power: float) -> tuple[int, tuple[bool, ...]]:
        """The PWM duty (0..255) and the direction pins' levels for ``power`` in [-1, 1]."""
        if self.reversed:
            power = -power
        duty = round(min(1.0, abs(power)) * 255)
        levels: tuple[bool, ...]
        if len(self.direction) == 2:
            levels = (power > 0, power < 0) if duty else (False, False)
        else:
            levels = (power >= 0,)
        return duty, levels

    def power(self, duty: int, levels: Sequence[bool]) -> float:
        """The power the pins command (the emulator's side of :meth:`levels`)."""
        if len(levels) == 2:
            a, b = levels
            sign = 1 if a and not b else -1 if b and not a else 0
        else:
            sign = 1 if levels[0] else -1
        power = sign * duty / 255.0
        return -power if self.reversed else power


@dataclass(frozen=True, slots=True)
class Wiring:
    """The robot file's ``hardware:`` section as Firmata sees it."""

    board: Board
    needs: tuple[PinNeed, ...]
    sensors: tuple[SensorPlan, ...]
    left: MotorPlan
    right: MotorPlan

    @classmethod
    def of(cls, robot: RobotConfig) -> Wiring:
        """The wiring of ``robot``; a UsageError when it has no ``hardware:`` section or a
        sensor no board pin can read."""
        hw = robot.hardware
        if hw is None:
            raise UsageError(
                f"robot '{robot.robot}' has no hardware: section, so the firmata backend does"
                " not know its pins: add one, as for the generated firmware (docs/hardware.md)"
            )
        board = hw.board_spec
        needs: list[PinNeed] = []
        sensors: list[SensorPlan] = []
        for name, cfg in robot.sensors.items():
            how = cfg.board_input
            wired = hw.sensors.get(name)
            if how is None or wired is None:
                raise UsageError(
                    f"sensor '{name}' (kind {cfg.kind}) is not wired to a board pin, so the"
                    " firmata backend cannot read it: wire it in hardware.sensors"
                )
            here: Loc = ("hardware", "sensors", name)
            numbers = []
            for i, pin in enumerate(wired.pins):
                number = board.pin(pin).arduino
                numbers.append(number)
                what = f"{name}[{i}] ({cfg.kind}), {_MODE_WORDS[_SENSOR_MODE[how]]}"
                needs.append(PinNeed((*here, "pins", i), pin, number, _SENSOR_MODE[how], what))
            dirs = None
            if how == "counter" and wired.direction_pins is not None:
                dirs = tuple(board.pin(p).arduino for p in wired.direction_pins)
                for i, pin in enumerate(wired.direction_pins):
                    what = f"{name}[{i}] direction, {_MODE_WORDS['pullup']}"
                    needs.append(
                        PinNeed((*here, "direction_pins", i), pin, dirs[i], "pullup", what)
                    )
            sensors.append(SensorPlan(name, how, tuple(numbers), dirs))
        motors = []
        for side in ("left", "right"):
            m: MotorDriverPins = getattr(hw.motor, side)
            here = ("hardware", "motor", side)
            pwm = board.pin(m.pwm_pin).arduino
            needs.append(PinNeed((*here, "pwm_pin"), m.pwm_pin, pwm, "pwm", f"{side} motor, PWM"))
            dirs = tuple(board.pin(p).arduino for p in m.direction_pins)
            for i, pin in enumerate(m.direction_pins):
                what = f"{side} motor direction {i + 1}, {_MODE_WORDS['output']}"
                needs.append(PinNeed((*here, "direction_pins", i), pin, dirs[i], "output", what))
            motors.append(MotorPlan(pwm, dirs, m.reversed))
        return cls(board, tuple(needs), tuple(sensors), motors[0], motors[1])


def standard_firmata(board: Board) -> list[PinCaps]:
    """The capability and analog-mapping replies of StandardFirmata 2.5 on ``board``.

    As its ``Boards.h`` has it for the ATmega328P: digital pins 2-19 take input, pull-up and
    output (0 and 1 are the serial link); A0-A5 also analog input; 3, 5, 6, 9, 10 and 11 PWM
    (8 bits); 2-13 servo; A4 and A5 I2C. The Nano's A6 and A7 are analog inputs only.
    """
    caps = []
    for p in board.pins:
        modes: dict[str, int] = {}
        if p.digital and p.reserved is None:
            modes.update(input=1, pullup=1, output=1)
        if p.analog is not None:
            modes["analog"] = 10
        if p.pwm is not None:
            modes["pwm"] = 8
        if p.digital and p.reserved is None and p.arduino <= 13:
            modes["servo"] = 14
        if p.name in ("A4", "A5"):
            modes["i2c"] = 1
        caps.append(PinCaps(p.arduino, modes, p.analog))
    return sorted(caps, key=lambda c: c.pin)


def _names(caps: Sequence[PinCaps], mode: str) -> str:
    found = [_pin_name(c) for c in caps if c.can(mode)]
    return ", ".join(found) if found else "none"


def _pin_name(c: PinCaps) -> str:
    return f"A{c.channel}" if c.channel is not None else f"D{c.pin}"


def _problems(needs: Sequence[PinNeed], caps: Sequence[PinCaps]) -> Iterator[tuple[PinNeed, str]]:
    for need in needs:
        if need.number >= len(caps):
            yield (
                need,
                (f"{need.name} is pin {need.number}, but the board has pins 0..{len(caps) - 1}"),
            )
            continue
        pin = caps[need.number]
        if not pin.can(need.mode):
            yield (
                need,
                (
                    f"{need.name} (Firmata pin {need.number}: {pin.describe()}) cannot be"
                    f" {_MODE_WORDS[need.mode]} on this board; its {_MODE_WORDS[need.mode]} pins"
                    f" are {_names(caps, need.mode)}: wire it to one of those"
                ),
            )


def mode_problems(needs: Sequence[PinNeed], caps: Sequence[PinCaps]) -> list[tuple[Loc, str]]:
    """Every pin the robot file needs in a mode the board lacks, located in the file."""
    return [(need.loc, message) for need, message in _problems(needs, caps)]


def pin_rows(needs: Sequence[PinNeed], caps: Sequence[PinCaps]) -> list[PinRow]:
    """The ``check --pins`` table: each pin wanted, against what the board offers."""
    from subsume.schema.backend import PinRow

    bad = {id(need) for need, _ in _problems(needs, caps)}
    rows = []
    for need in needs:
        offered = caps[need.number].describe() if need.number < len(caps) else "absent"
        rows.append(PinRow(need.name, need.what, offered, id(need) not in bad))
    return rows
