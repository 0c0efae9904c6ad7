"""Wire protocol v2's messages, between the host and the robot's microcontroller.

Every message travels in one frame of :mod:`subsume.backends.serial.framing` (COBS, a
``type | seq | body | crc`` packet, CRC-16/CCITT-FALSE, ``0x00`` delimiter). The device
answers a HELLO request with its manifest in MANIFEST parts
(:mod:`subsume.backends.serial.manifest`), CONFIG with ACK, and streams SENSORS frames whose
readings the manifest lays out; the host sends MOTOR frames. ``docs/serial-protocol.md``
describes every byte; the generated firmware (``subsume/hardware/sketch/firmware.ino``) is
the C side.

Example::

    >>> wire = encode_frame(Motor.from_powers(0.5, -0.25), seq=7)
    >>> decoder = FrameDecoder()
    >>> [frame] = decoder.feed(wire)
    >>> frame.seq, frame.message.powers()
    (7, (0.5, -0.25))

This module uses the standard library only, so it can be imported without pyserial.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar, TypeAlias

from subsume.backends.serial.framing import (
    CRC_SIZE,
    HEADER_SIZE,
    MAX_FRAME,
    MAX_PACKET,
    LengthError,
    ProtocolError,
    StreamDecoder,
    UnknownTypeError,
    cobs_decode,
    encode_packet,
    split_packet,
)

__all__ = [
    "CAP_CONFIG",
    "CAP_MOTOR_TIMEOUT",
    "MAX_FRAME",
    "MAX_PACKET",
    "PROTOCOL_VERSION",
    "Ack",
    "Config",
    "Frame",
    "FrameDecoder",
    "HelloRequest",
    "ManifestPart",
    "Message",
    "Motor",
    "Sensors",
    "decode_frame",
    "encode_frame",
]

PROTOCOL_VERSION = 2

DEFAULT_BAUD = 115200
"""Default line speed, 8 data bits, no parity, 1 stop bit."""

TYPE_HELLO = 0x01
TYPE_CONFIG = 0x02
TYPE_MOTOR = 0x03
TYPE_ACK = 0x05
TYPE_MANIFEST = 0x06
TYPE_SENSORS = 0x07
# 0x04 was protocol v1's fixed SENSORS frame: never reused, so an old board's frames are
# counted as unknown types instead of being misread.

CAP_MOTOR_TIMEOUT = 1 << 0
"""Manifest capability: the device stops the motors when MOTOR frames stop arriving."""
CAP_CONFIG = 1 << 1
"""Manifest capability: the device applies CONFIG (report period, motor timeout)."""

FLAG_MOTOR_TIMEOUT = 1 << 0
"""SENSORS flag: the motors are stopped because no valid MOTOR frame came within the timeout."""
FLAG_CONFIGURED = 1 << 1
"""SENSORS flag: a CONFIG frame was received since the device booted."""
FLAG_MOTOR_ACTIVE = 1 << 2
"""SENSORS flag: the last applied MOTOR command was non-zero (and has not timed out)."""
# Bits 3..7 are reserved: devices send them as 0 and hosts ignore them.

MOTOR_SCALE = 1000
"""MOTOR fields are powers scaled so that ``±MOTOR_SCALE`` means ``±1.0``."""

DEFAULT_REPORT_PERIOD_MS = 20
DEFAULT_MOTOR_TIMEOUT_MS = 250

MANIFEST_CHUNK = 96
"""Manifest bytes per MANIFEST part (the last part may be shorter)."""
MAX_READINGS = MAX_PACKET - HEADER_SIZE - CRC_SIZE - 5
"""Most bytes of packed readings one SENSORS frame can carry (after time and flags)."""


def _check(name: str, value: int, lo: int, hi: int) -> None:
    if not lo <= value <= hi:
        raise ValueError(f"{name} must be in {lo}..{hi}, got {value}")


@dataclass(frozen=True, slots=True)
class HelloRequest:
    """Host → device, empty body: "please identify yourself"; the device sends its manifest."""

    TYPE: ClassVar[int] = TYPE_HELLO
    BODY_SIZE: ClassVar[int] = 0

    def encode_body(self) -> bytes:
        return b""

    @classmethod
    def decode_body(cls, body: bytes) -> HelloRequest:
        return cls()


@dataclass(frozen=True, slots=True)
class Config:
    """Host → device: how often to report and how long MOTOR commands stay valid.

    The device answers with :class:`Ack`. It raises a ``report_period_ms`` below 5 to 5, and
    treats ``motor_timeout_ms == 0`` as the default 250 (the timeout cannot be switched off).
    """

    TYPE: ClassVar[int] = TYPE_CONFIG
    BODY_SIZE: ClassVar[int] = 4
    _FORMAT: ClassVar[struct.Struct] = struct.Struct("<HH")

    report_period_ms: int = DEFAULT_REPORT_PERIOD_MS
    motor_timeout_ms: int = DEFAULT_MOTOR_TIMEOUT_MS

    def __post_init__(self) -> None:
        _check("report_period_ms", self.report_period_ms, 0, 0xFFFF)
        _check("motor_timeout_ms", self.motor_timeout_ms, 0, 0xFFFF)

    def encode_body(self) -> bytes:
        return self._FORMAT.pack(self.report_period_ms, self.motor_timeout_ms)

    @classmethod
    def decode_body(cls, body: bytes) -> Config:
        return cls(*cls._FORMAT.unpack(body))


def _scale_power(power: float) -> int:
    if math.isnan(power):
        return 0  # a NaN command is a bug upstream; stopping is the safe reading of it
    return round(max(-1.0, min(1.0, power)) * MOTOR_SCALE)


@dataclass(frozen=True, slots=True)
class Motor:
    """Host → device: left and right motor powers, scaled so ``±1000`` is ``±1.0``.

    The wire fields are ``i16``; the device clamps them to ``±1000``.

    >>> Motor.from_powers(1.5, -0.25)
    Motor(left=1000, right=-250)
    """

    TYPE: ClassVar[int] = TYPE_MOTOR
    BODY_SIZE: ClassVar[int] = 4
    _FORMAT: ClassVar[struct.Struct] = struct.Struct("<hh")

    left: int
    right: int

    def __post_init__(self) -> None:
        _check("left", self.left, -0x8000, 0x7FFF)
        _check("right", self.right, -0x8000, 0x7FFF)

    @classmethod
    def from_powers(cls, left: float, right: float) -> Motor:
        """Scale powers in ``[-1, 1]`` (clamped; NaN becomes 0) to wire units."""
        return cls(_scale_power(left), _scale_power(right))

    @classmethod
    def stop(cls) -> Motor:
        return cls(0, 0)

    def powers(self) -> tuple[float, float]:
        """The powers this frame commands, clamped to ``[-1, 1]`` as the device applies them."""
        scale = float(MOTOR_SCALE)
        return (
            max(-1.0, min(1.0, self.left / scale)),
            max(-1.0, min(1.0, self.right / scale)),
        )

    def encode_body(self) -> bytes:
        return self._FORMAT.pack(self.left, self.right)

    @classmethod
    def decode_body(cls, body: bytes) -> Motor:
        return cls(*cls._FORMAT.unpack(body))


@dataclass(frozen=True, slots=True)
class Ack:
    """Device → host: the frame of type ``acked_type`` was received and applied (CONFIG)."""

    TYPE: ClassVar[int] = TYPE_ACK
    BODY_SIZE: ClassVar[int] = 1

    acked_type: int

    def __post_init__(self) -> None:
        _check("acked_type", self.acked_type, 0, 0xFF)

    def encode_body(self) -> bytes:
        return bytes((self.acked_type,))

    @classmethod
    def decode_body(cls, body: bytes) -> Ack:
        return cls(body[0])


@dataclass(frozen=True, slots=True)
class ManifestPart:
    """Device → host: part ``index`` of ``total`` of the manifest's bytes (the HELLO answer)."""

    TYPE: ClassVar[int] = TYPE_MANIFEST

    index: int
    total: int
    chunk: bytes

    def __post_init__(self) -> None:
        _check("index", self.index, 0, 0xFE)
        _check("total", self.total, self.index + 1, 0xFF)
        _check("chunk length", len(self.chunk), 1, MANIFEST_CHUNK)

    def encode_body(self) -> bytes:
        return bytes((self.index, self.total)) + self.chunk

    @classmethod
    def decode_body(cls, body: bytes) -> ManifestPart:
        if len(body) < 3:
            raise LengthError(f"MANIFEST body is 3..{MANIFEST_CHUNK + 2} bytes, got {len(body)}")
        try:
            return cls(body[0], body[1], body[2:])
        except ValueError as exc:
            raise LengthError(str(exc)) from None


@dataclass(frozen=True, slots=True)
class Sensors:
    """Device → host, every report period: device time, flags, then the packed readings.

    ``readings`` is laid out by the manifest
    (:class:`~subsume.backends.serial.manifest.ReadingsLayout` takes it apart);
    ``device_time_ms`` wraps after about 49.7 days.
    """

    TYPE: ClassVar[int] = TYPE_SENSORS
    _HEAD: ClassVar[struct.Struct] = struct.Struct("<IB")

    device_time_ms: int
    flags: int
    readings: bytes

    def __post_init__(self) -> None:
        _check("device_time_ms", self.device_time_ms, 0, 0xFFFFFFFF)
        _check("flags", self.flags, 0, 0xFF)
        _check("readings length", len(self.readings), 0, MAX_READINGS)

    @property
    def motors_stopped_by_timeout(self) -> bool:
        return bool(self.flags & FLAG_MOTOR_TIMEOUT)

    @property
    def configured(self) -> bool:
        return bool(self.flags & FLAG_CONFIGURED)

    @property
    def motor_active(self) -> bool:
        return bool(self.flags & FLAG_MOTOR_ACTIVE)

    def encode_body(self) -> bytes:
        return self._HEAD.pack(self.device_time_ms, self.flags) + self.readings

    @classmethod
    def decode_body(cls, body: bytes) -> Sensors:
        if len(body) < 5:
            raise LengthError(f"SENSORS body is at least 5 bytes, got {len(body)}")
        t, flags = cls._HEAD.unpack_from(body)
        return cls(t, flags, bytes(body[5:]))


Message: TypeAlias = HelloRequest | ManifestPart | Config | Motor | Sensors | Ack
"""Every message of protocol v2."""

_Fixed: TypeAlias = type[HelloRequest] | type[Config] | type[Motor] | type[Ack]


def _fixed(cls: _Fixed) -> Callable[[bytes], Message]:
    def decode(body: bytes) -> Message:
        if len(body) != cls.BODY_SIZE:
            raise LengthError(f"{cls.__name__} body is {cls.BODY_SIZE} bytes, got {len(body)}")
        return cls.decode_body(body)

    return decode


_DECODERS: dict[int, Callable[[bytes], Message]] = {
    TYPE_HELLO: _fixed(HelloRequest),
    TYPE_CONFIG: _fixed(Config),
    TYPE_MOTOR: _fixed(Motor),
    TYPE_ACK: _fixed(Ack),
    TYPE_MANIFEST: ManifestPart.decode_body,
    TYPE_SENSORS: Sensors.decode_body,
}


@dataclass(frozen=True, slots=True)
class Frame:
    """One good frame: its sequence number and the message it carried."""

    seq: int
    message: Message


def encode_frame(msg: Message, seq: int) -> bytes:
    """The bytes to write for ``msg``: COBS-encoded packet plus the ``0x00`` delimiter.

    >>> encode_frame(HelloRequest(), seq=0).hex()
    '0201033e2e00'
    """
    return encode_packet(msg.TYPE, seq, msg.encode_body())


def decode_packet(packet: bytes) -> Frame:
    """Check and parse one decoded packet; raise a :class:`ProtocolError` subclass."""
    msg_type, seq, body = split_packet(packet)
    decode = _DECODERS.get(msg_type)
    if decode is None:
        raise UnknownTypeError(f"unknown message type 0x{msg_type:02x}")
    try:
        return Frame(seq, decode(body))
    except ValueError as exc:
        if isinstance(exc, ProtocolError):
            raise
        raise LengthError(str(exc)) from None


def decode_frame(frame: bytes) -> Frame:
    """Decode one frame's COBS bytes (a trailing delimiter is allowed) into a :class:`Frame`."""
    if frame.endswith(b"\x00"):
        frame = frame[:-1]
    if len(frame) > MAX_FRAME:
        raise LengthError(f"frame of {len(frame)} bytes exceeds MAX_FRAME={MAX_FRAME}")
    return decode_packet(cobs_decode(frame))


class FrameDecoder(StreamDecoder[Frame]):
    """The protocol's streaming receiver: never raises, counts, resynchronises
    (:class:`~subsume.backends.serial.framing.StreamDecoder`).

    >>> decoder = FrameDecoder()
    >>> decoder.feed(b"junk\\x00" + encode_frame(Sensors(5, 2, b"\\x01\\x02"), seq=9))
    [Frame(seq=9, message=Sensors(device_time_ms=5, flags=2, readings=b'\\x01\\x02'))]
    >>> decoder.cobs_errors, decoder.resyncs
    (1, 1)
    """

    def _decode_run(self, run: bytes) -> Frame:
        return decode_packet(cobs_decode(run))

    def _seq(self, frame: Frame) -> int:
        return frame.seq
