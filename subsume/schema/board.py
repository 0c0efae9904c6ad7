"""The microcontroller boards a robot file's ``hardware:`` section may name, pin by pin.

A pin is written as the board's silk screen says: ``D5`` (or just ``5``) for a digital pin,
``A0`` for an analogue one. Each board says which of its pins can do what (analogue input,
digital input or output, PWM, external interrupt) and where each pin sits on the
microcontroller's ports and timers, so that the firmware generator, the pin checks and an
emulator of the chip (simavr's ``ioport`` and ``timer`` IRQs) all read one table.

>>> UNO.pin("A0").analog, UNO.pin("D5").pwm, UNO.pin("D2").interrupt
(0, 'OC0B', 0)
>>> UNO.pin("D4").port
('D', 4)
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["BOARDS", "NANO", "UNO", "Board", "BoardPin"]


@dataclass(frozen=True, slots=True)
class BoardPin:
    """One pin of a board: its name and what it can do.

    ``arduino`` is the pin's number in the Arduino core (``A0`` is 14 on an Uno); ``port`` is
    the AVR port and bit behind it (None for an analogue-only pin); ``analog`` its ADC
    channel; ``pwm`` the timer output that ``analogWrite`` drives (``OC0B``); ``interrupt``
    the external interrupt (INT0 = 0) it can raise; ``reserved`` why it cannot be used
    (the serial link's RX and TX).
    """

    name: str
    arduino: int
    port: tuple[str, int] | None
    analog: int | None = None
    pwm: str | None = None
    interrupt: int | None = None
    reserved: str | None = None

    @property
    def digital(self) -> bool:
        """True when the pin can be a digital input or output."""
        return self.port is not None

    @property
    def c_name(self) -> str:
        """The pin as the firmware names it: the core's ``A0`` macro, or the number."""
        return self.name if self.analog is not None else str(self.arduino)


@dataclass(frozen=True, slots=True)
class Board:
    """A board: its name for the build (``BOARD_TAG`` of arduino-mk), its chip and pins."""

    name: str
    mcu: str
    f_cpu_hz: int
    board_tag: str
    board_sub: str | None
    pins: tuple[BoardPin, ...]

    def pin(self, name: str) -> BoardPin:
        """The pin called ``name``; raise KeyError when the board has none."""
        for p in self.pins:
            if p.name == name:
                return p
        raise KeyError(name)

    def has(self, name: str) -> bool:
        return any(p.name == name for p in self.pins)

    def names(self, *, analog: bool = False) -> str:
        """The board's pin names for a message (``D2..D13, A0..A5``)."""
        digital = [p.name for p in self.pins if p.name.startswith("D") and p.reserved is None]
        analogue = [p.name for p in self.pins if p.analog is not None]
        if analog:
            return f"{analogue[0]}..{analogue[-1]}"
        return f"{digital[0]}..{digital[-1]}, {analogue[0]}..{analogue[-1]}"


# ATmega328P: D0-D7 are PD0-PD7, D8-D13 PB0-PB5, A0-A5 PC0-PC5 (ADC0-ADC5). analogWrite drives
# D5/D6 from timer 0 (which also keeps millis(), about 980 Hz), D9/D10 from timer 1 and D3/D11
# from timer 2 (about 490 Hz). attachInterrupt reaches INT0 on D2 and INT1 on D3.
_PWM = {3: "OC2B", 5: "OC0B", 6: "OC0A", 9: "OC1A", 10: "OC1B", 11: "OC2A"}
_INTERRUPT = {2: 0, 3: 1}
_RESERVED = {0: "the serial link's RX", 1: "the serial link's TX"}


def _atmega328p_pins(analog_only: int) -> tuple[BoardPin, ...]:
    pins = [
        BoardPin(
            f"D{n}",
            n,
            ("D", n) if n < 8 else ("B", n - 8),
            pwm=_PWM.get(n),
            interrupt=_INTERRUPT.get(n),
            reserved=_RESERVED.get(n),
        )
        for n in range(14)
    ]
    pins += [BoardPin(f"A{n}", 14 + n, ("C", n), analog=n) for n in range(6)]
    # The Nano's A6 and A7 reach the ADC only: no port bit, so no digital use.
    pins += [BoardPin(f"A{n}", 14 + n, None, analog=n) for n in range(6, 6 + analog_only)]
    return tuple(pins)


UNO = Board("uno", "atmega328p", 16_000_000, "uno", None, _atmega328p_pins(0))
"""Arduino Uno (ATmega328P, 16 MHz)."""
NANO = Board("nano", "atmega328p", 16_000_000, "nano", "atmega328", _atmega328p_pins(2))
"""Arduino Nano (ATmega328P, 16 MHz): the Uno's pins plus the analogue-only A6 and A7."""

BOARDS: dict[str, Board] = {b.name: b for b in (UNO, NANO)}
