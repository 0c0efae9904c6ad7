"""The robot's ``hardware:`` section seen from the emulated chip: which pin each reading drives
and which pins drive each wheel.

Each sensor kind says how its elements attach to a board (``SensorConfig.board_input``), so
nothing here knows a kind by name. The simulator's sensor models already give the raw readings
the firmware would measure (ADC counts, switch states, tick counts); this module puts them on
the pins so that the firmware measures exactly those:

- ``analog``: ADC counts back to the millivolts that convert to them (simavr converts
  ``mv * 1023 / AVcc``, rounding down);
- ``digital``: a closed switch (raw 1) pulls its pin LOW (active low, as the firmware's
  pull-up reads it), an open one leaves it HIGH;
- ``counter``: each new tick is one rising edge on the interrupt pin, spread over the physics
  step in which the wheel travelled it, with the direction pin HIGH going forward.

The motors go the other way: each wheel's power is its PWM pin's duty (the timer's compare
value while the timer drives the pin, else the pin's own level), signed by its direction pins.

>>> millivolts(512, 5000)
2503
>>> (2503 * 1023) // 5000
512
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from subsume.errors import BackendError

if TYPE_CHECKING:
    from subsume.backends.firmware.avr import Avr
    from subsume.schema.board import Board
    from subsume.schema.robot import RobotConfig

__all__ = ["MotorPins", "SensorDriver", "Wiring", "millivolts"]

#: The ATmega328P's port registers in data space (PINx = PORTx - 2, DDRx = PORTx - 1).
_PORT_ADDR = {"B": 0x25, "C": 0x28, "D": 0x2B}
#: ``analogWrite``'s timer outputs: (TCCRnA address, COM bits' shift, OCRn address). Arduino's
#: core runs all three timers in 8-bit PWM modes, so each compare value is one byte.
_PWM_REG = {
    "OC0A": (0x44, 6, 0x47),
    "OC0B": (0x44, 4, 0x48),
    "OC1A": (0x80, 6, 0x88),
    "OC1B": (0x80, 4, 0x8A),
    "OC2A": (0xB0, 6, 0xB3),
    "OC2B": (0xB0, 4, 0xB4),
}
_ADC_MAX = 1023


def millivolts(counts: int, vcc_mv: int) -> int:
    """The smallest voltage (mV) that a 10-bit ADC against ``vcc_mv`` reads as ``counts``."""
    counts = 0 if counts < 0 else _ADC_MAX if counts > _ADC_MAX else counts
    return -(-counts * vcc_mv // _ADC_MAX)


@dataclass(slots=True)
class SensorDriver:
    """One sensor's pins and the way its raw readings drive them."""

    name: str
    board_input: str
    #: ADC channels (analog) or (port, bit) per element.
    channels: tuple[int, ...]
    pins: tuple[tuple[str, int], ...]
    direction_pins: tuple[tuple[str, int], ...] | None
    #: The last raw reading put on the pins (counters: the tick count).
    last: tuple[int, ...] | None = None

    def apply(self, avr: Avr, raw: tuple[int, ...], step_cycles: int) -> None:
        """Put ``raw`` on the pins; counters spread their new ticks over ``step_cycles``."""
        last = self.last
        if self.board_input == "analog":
            if raw != last:
                vcc = avr.vcc_mv
                for ch, counts in zip(self.channels, raw, strict=True):
                    avr.set_adc_mv(ch, millivolts(counts, vcc))
        elif self.board_input == "digital":
            if raw != last:
                for (port, bit), closed in zip(self.pins, raw, strict=True):
                    avr.set_pin(port, bit, not closed)
        elif last is not None:
            for i, ((port, bit), now, before) in enumerate(zip(self.pins, raw, last, strict=True)):
                ticks = now - before
                if ticks == 0:
                    continue
                if self.direction_pins is not None:
                    dport, dbit = self.direction_pins[i]
                    avr.set_pin(dport, dbit, ticks > 0)
                toggles = 2 * abs(ticks)
                # One more gap than toggles: the last edge falls inside this step, before the
                # direction pin may change for the next.
                avr.pulse(port, bit, toggles, max(1, step_cycles // (toggles + 1)))
        self.last = raw

    def start(self, avr: Avr) -> None:
        """The pins' levels before the first reading: switches open, counters forward."""
        if self.board_input == "digital":
            for port, bit in self.pins:
                avr.set_pin(port, bit, True)
        elif self.board_input == "counter":
            for port, bit in self.pins:
                avr.set_pin(port, bit, False)
            for port, bit in self.direction_pins or ():
                avr.set_pin(port, bit, True)


@dataclass(frozen=True, slots=True)
class MotorPins:
    """One motor driver's inputs as the emulated chip drives them."""

    pwm_port: tuple[str, int]
    pwm: tuple[int, int, int] | None
    direction: tuple[tuple[str, int], ...]
    reversed: bool

    def power(self, peek: Callable[[int], int]) -> float:
        """The wheel power in [-1, 1] the pins command now."""
        levels = [bool(peek(_PORT_ADDR[p]) >> b & 1) for p, b in self.direction]
        if len(levels) == 2:
            a, b = levels
            sign = 1 if a and not b else -1 if b and not a else 0
        else:
            sign = 1 if levels[0] else -1
        if sign == 0:
            return 0.0
        duty = _duty(peek, self.pwm_port, self.pwm)
        power = sign * duty
        return -power if self.reversed else power


def _duty(
    peek: Callable[[int], int], port: tuple[str, int], pwm: tuple[int, int, int] | None
) -> float:
    if pwm is not None:
        tccr, shift, ocr = pwm
        com = peek(tccr) >> shift & 0b11
        if com == 0b10:  # non-inverting PWM: the timer drives the pin
            return peek(ocr) / 255.0
        if com == 0b11:
            return 1.0 - peek(ocr) / 255.0
    name, bit = port
    return 1.0 if peek(_PORT_ADDR[name]) >> bit & 1 else 0.0


@dataclass(frozen=True, slots=True)
class Wiring:
    """Every sensor's driver and both motors' pins, from the robot file's ``hardware:``."""

    board: Board
    sensors: tuple[SensorDriver, ...]
    left: MotorPins
    right: MotorPins

    @classmethod
    def of(cls, robot: RobotConfig) -> Wiring:
        """The wiring of ``robot``; a BackendError when it has no ``hardware:`` section or wires
        a sensor whose kind no firmware reads."""
        hw = robot.hardware
        if hw is None:
            raise BackendError(
                f"robot '{robot.robot}' has no hardware: section, so the firmware backend does"
                " not know its pins: add one (docs/hardware.md)"
            )
        board = hw.board_spec
        drivers = []
        for name, cfg in robot.sensors.items():
            how = cfg.board_input
            wired = hw.sensors.get(name)
            if how is None or wired is None:
                raise BackendError(
                    f"sensor '{name}' (kind {cfg.kind}) is not wired to a board pin the"
                    " firmware reads, so the firmware backend cannot drive it"
                )
            pins = [board.pin(p) for p in wired.pins]
            dirs = None
            if wired.direction_pins is not None:
                dirs = tuple(_port(board.pin(p).port, p) for p in wired.direction_pins)
            drivers.append(
                SensorDriver(
                    name,
                    how,
                    tuple(-1 if p.analog is None else p.analog for p in pins),
                    tuple((("C", 0) if p.port is None else p.port) for p in pins),
                    dirs,
                )
            )
        return cls(
            board, tuple(drivers), _motor(board, hw.motor.left), _motor(board, hw.motor.right)
        )


def _port(port: tuple[str, int] | None, name: str) -> tuple[str, int]:
    if port is None:
        raise BackendError(f"pin {name} is analogue-only and cannot be a digital pin")
    return port


def _motor(board: Board, pins: object) -> MotorPins:
    from subsume.schema.hardware import MotorDriverPins

    assert isinstance(pins, MotorDriverPins)
    pwm = board.pin(pins.pwm_pin)
    return MotorPins(
        _port(pwm.port, pins.pwm_pin),
        None if pwm.pwm is None else _PWM_REG[pwm.pwm],
        tuple(_port(board.pin(p).port, p) for p in pins.direction_pins),
        pins.reversed,
    )
