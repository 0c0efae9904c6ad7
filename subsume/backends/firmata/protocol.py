"""The Firmata 2.x protocol as far as StandardFirmata speaks it: command bytes, pin modes, and
the capability and analog-mapping replies, read and written.

Firmata is MIDI-shaped: a command byte has its top bit set, data bytes are 7-bit. Values wider
than 7 bits travel as LSB, MSB pairs (``14-bit``); a SysEx message is ``0xF0 CMD data 0xF7``.
Both the host's client (:mod:`~subsume.backends.firmata.client`) and the device emulator
(:mod:`~subsume.backends.firmata.emulator`) read the board's pins through :class:`PinCaps`.

>>> caps = parse_capabilities([0x00, 1, 0x0B, 1, 0x01, 1, 0x03, 8, 0x7F, 0x7F])
>>> caps[0].can("pwm"), caps[0].can("analog"), caps[1].modes
(True, False, {})
>>> capability_reply(caps) == bytes([0xF0, 0x6C, 0, 1, 11, 1, 1, 1, 3, 8, 0x7F, 0x7F, 0xF7])
True
>>> two_bytes(1000), from_two_bytes(0x68, 0x07)
(b'h\\x07', 1000)
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

__all__ = [
    "MODES",
    "MODE_NAMES",
    "PinCaps",
    "analog_mapping_reply",
    "capability_reply",
    "from_two_bytes",
    "parse_analog_mapping",
    "parse_capabilities",
    "two_bytes",
]

# Commands (Firmata.h / the protocol document's "Message types").
DIGITAL_MESSAGE = 0x90  #: | port; two bytes: the port's 8 pins (LSB 0-6, MSB bit 7)
ANALOG_MESSAGE = 0xE0  #: | pin (or channel); two bytes: a 14-bit value
REPORT_ANALOG = 0xC0  #: | channel; one byte: 0 off, 1 on
REPORT_DIGITAL = 0xD0  #: | port; one byte: 0 off, 1 on
SET_PIN_MODE = 0xF4  #: pin, mode
SET_DIGITAL_PIN_VALUE = 0xF5  #: pin, value
REPORT_VERSION = 0xF9  #: major, minor (the protocol's version)
SYSTEM_RESET = 0xFF
START_SYSEX = 0xF0
END_SYSEX = 0xF7

# SysEx commands.
ANALOG_MAPPING_QUERY = 0x69
ANALOG_MAPPING_RESPONSE = 0x6A
CAPABILITY_QUERY = 0x6B
CAPABILITY_RESPONSE = 0x6C
PIN_STATE_QUERY = 0x6D
PIN_STATE_RESPONSE = 0x6E
EXTENDED_ANALOG = 0x6F
STRING_DATA = 0x71
REPORT_FIRMWARE = 0x79
SAMPLING_INTERVAL = 0x7A

#: Pin modes by name, as the protocol numbers them.
MODES: dict[str, int] = {
    "input": 0x00,
    "output": 0x01,
    "analog": 0x02,
    "pwm": 0x03,
    "servo": 0x04,
    "i2c": 0x06,
    "pullup": 0x0B,
}
MODE_NAMES: dict[int, str] = {v: k for k, v in MODES.items()}
#: An analog-mapping entry for a pin that is no analog input.
NO_CHANNEL = 0x7F
#: The version of the protocol StandardFirmata 2.5 reports.
PROTOCOL_VERSION = (2, 5)


@dataclass(frozen=True, slots=True)
class PinCaps:
    """What one pin of a board can do: mode name -> resolution in bits."""

    pin: int
    modes: Mapping[str, int]
    #: The pin's analog channel (A0 is channel 0), or None.
    channel: int | None = None

    def can(self, mode: str) -> bool:
        return mode in self.modes

    def describe(self) -> str:
        """The pin's modes for a person: ``digital in/out, PWM`` (``absent`` for none)."""
        words = []
        if self.can("input") or self.can("output"):
            both = self.can("input") and self.can("output")
            words.append(
                "digital in/out" if both else "digital " + ("in" if self.can("input") else "out")
            )
        if self.can("analog"):
            words.append(f"analog in A{self.channel}" if self.channel is not None else "analog in")
        if self.can("pwm"):
            words.append("PWM")
        return ", ".join(words) if words else "no modes"


def two_bytes(value: int) -> bytes:
    """A 14-bit value as Firmata's LSB, MSB pair of 7-bit bytes."""
    return bytes((value & 0x7F, (value >> 7) & 0x7F))


def from_two_bytes(lsb: int, msb: int) -> int:
    return (lsb & 0x7F) | (msb & 0x7F) << 7


def parse_capabilities(data: Sequence[int]) -> list[PinCaps]:
    """The body of a CAPABILITY_RESPONSE (between 0x6C and 0xF7): each pin's (mode,
    resolution) pairs, ended by 0x7F."""
    pins: list[PinCaps] = []
    modes: dict[str, int] = {}
    i = 0
    while i < len(data):
        byte = data[i]
        if byte == 0x7F:
            pins.append(PinCaps(len(pins), modes))
            modes = {}
            i += 1
            continue
        if i + 1 >= len(data):
            raise ValueError("a capability reply cut off inside a pin's modes")
        modes[MODE_NAMES.get(byte, f"mode {byte:#04x}")] = data[i + 1]
        i += 2
    if modes:
        raise ValueError("a capability reply whose last pin has no end (0x7F)")
    return pins


def parse_analog_mapping(data: Sequence[int]) -> dict[int, int]:
    """The body of an ANALOG_MAPPING_RESPONSE: pin -> analog channel, for analog pins."""
    return {pin: ch for pin, ch in enumerate(data) if ch != NO_CHANNEL}


def with_channels(caps: Iterable[PinCaps], mapping: Mapping[int, int]) -> list[PinCaps]:
    """The pins with their analog channels from an analog mapping."""
    return [PinCaps(p.pin, p.modes, mapping.get(p.pin)) for p in caps]


def capability_reply(pins: Iterable[PinCaps]) -> bytes:
    out = bytearray((START_SYSEX, CAPABILITY_RESPONSE))
    for p in pins:
        for name, resolution in p.modes.items():
            out += bytes((MODES[name], resolution))
        out.append(0x7F)
    out.append(END_SYSEX)
    return bytes(out)


def analog_mapping_reply(pins: Iterable[PinCaps]) -> bytes:
    body = bytes(NO_CHANNEL if p.channel is None else p.channel for p in pins)
    return bytes((START_SYSEX, ANALOG_MAPPING_RESPONSE)) + body + bytes((END_SYSEX,))
