"""Wire protocol v1 (and the framing v2 shares) between the host and the robot's microcontroller.

A frame on the wire is a COBS-encoded *packet* followed by one ``0x00`` delimiter::

    packet = type:u8 | seq:u8 | body | crc:u16

``crc`` is CRC-16/CCITT-FALSE over ``type | seq | body``, little-endian like every other
multi-byte field. ``docs/serial-protocol.md`` describes every byte; this module is the Python
side of that document; the generated firmware (``subsume/hardware/sketch/firmware.ino``)
is the C side of v2, which keeps this framing.

Example::

    >>> wire = encode_frame(Motor.from_powers(0.5, -0.25), seq=7)
    >>> decoder = FrameDecoder()
    >>> [frame] = decoder.feed(wire)
    >>> frame.seq, frame.message.powers()
    (7, (0.5, -0.25))

This module uses the standard library only, so it can be imported without pyserial.
"""

from __future__ import annotations

import binascii
import math
import struct
from dataclasses import dataclass
from typing import ClassVar, Generic, TypeAlias, TypeVar

PROTOCOL_VERSION = 1

DEFAULT_BAUD = 115200
"""Default line speed, 8 data bits, no parity, 1 stop bit."""

MAX_PACKET = 64
"""Largest decoded packet (type, seq, body and CRC) either side may send, in bytes."""

MAX_FRAME = 80
"""Most encoded bytes a receiver buffers before a delimiter.

The largest legal packet encodes to ``MAX_PACKET + 1`` = 65 bytes; the margin leaves room for
future messages without changing receivers. Longer runs are discarded up to the next ``0x00``.
"""

DELIMITER = b"\x00"
HEADER_SIZE = 2  # type, seq
CRC_SIZE = 2
CRC_INIT = 0xFFFF

TYPE_HELLO = 0x01
TYPE_CONFIG = 0x02
TYPE_MOTOR = 0x03
TYPE_SENSORS = 0x04
TYPE_ACK = 0x05

CAP_ENCODER = 1 << 0
"""HELLO capability: the device counts passive-wheel encoder ticks."""
CAP_MOTOR_TIMEOUT = 1 << 1
"""HELLO capability: the device stops the motors when MOTOR frames stop arriving."""
# Bits 2..15 are reserved: devices send them as 0 and hosts ignore them.

FLAG_MOTOR_TIMEOUT = 1 << 0
"""SENSORS flag: the motors are stopped because no valid MOTOR frame came within the timeout."""
FLAG_CONFIGURED = 1 << 1
"""SENSORS flag: a CONFIG frame was received since the device booted."""
FLAG_MOTOR_ACTIVE = 1 << 2
"""SENSORS flag: the last applied MOTOR command was non-zero (and has not timed out)."""
# Bits 3..7 are reserved: devices send them as 0 and hosts ignore them.

MOTOR_SCALE = 1000
"""MOTOR fields are powers scaled so that ``±MOTOR_SCALE`` means ``±1.0``."""
ADC_MAX = 1023
"""Light and range readings are raw 10-bit ADC counts, ``0..ADC_MAX``."""

DEFAULT_REPORT_PERIOD_MS = 20
DEFAULT_MOTOR_TIMEOUT_MS = 250
V1_LIGHT_CHANNELS = 4
V1_RANGE_CHANNELS = 2


class ProtocolError(ValueError):
    """A packet or frame is not valid protocol v1."""


class CobsError(ProtocolError):
    """The bytes between two delimiters are not valid COBS."""


class CrcError(ProtocolError):
    """The packet's CRC does not match its contents."""


class LengthError(ProtocolError):
    """The packet is too short or too long, or its body has the wrong length for its type."""


class UnknownTypeError(ProtocolError):
    """The packet's type byte names no message of this protocol version."""


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final XOR).

    >>> hex(crc16(b"123456789"))
    '0x29b1'
    """
    return binascii.crc_hqx(data, CRC_INIT)


def cobs_encode(data: bytes) -> bytes:
    """Encode ``data`` with Consistent Overhead Byte Stuffing; the result holds no ``0x00``.

    >>> cobs_encode(b"\\x11\\x00\\x22").hex()
    '02110222'
    """
    out = bytearray()
    runs = data.split(b"\x00")
    last = len(runs) - 1
    for index, run in enumerate(runs):
        # A zero-free run becomes blocks of at most 254 bytes; a 0xFF block implies no zero.
        start = 0
        while len(run) - start >= 0xFE:
            out.append(0xFF)
            out += run[start : start + 0xFE]
            start += 0xFE
        if start and start == len(run) and index == last:
            break  # canonical form: no empty block after a final 0xFF block
        out.append(len(run) - start + 1)
        out += run[start:]
    return bytes(out)


def cobs_decode(data: bytes) -> bytes:
    """Decode one COBS block sequence (without its delimiter); raise :class:`CobsError`.

    >>> cobs_decode(bytes.fromhex("02110222"))
    b'\\x11\\x00"'
    """
    out = bytearray()
    n = len(data)
    if n == 0:
        raise CobsError("empty COBS frame")
    i = 0
    while i < n:
        code = data[i]
        end = i + code
        if code == 0:
            raise CobsError(f"zero byte at offset {i} inside a COBS frame")
        if end > n:
            raise CobsError(f"COBS block at offset {i} runs past the end of the frame")
        block = data[i + 1 : end]
        if 0 in block:
            raise CobsError(f"zero byte inside the COBS block at offset {i}")
        out += block
        if code != 0xFF and end < n:
            out.append(0)
        i = end
    return bytes(out)


def _check_range(name: str, value: int, lo: int, hi: int) -> None:
    if not lo <= value <= hi:
        raise ValueError(f"{name} must be in {lo}..{hi}, got {value}")


@dataclass(frozen=True, slots=True)
class HelloRequest:
    """Host → device, empty body: "please identify yourself"; the device answers :class:`Hello`."""

    TYPE: ClassVar[int] = TYPE_HELLO
    BODY_SIZE: ClassVar[int] = 0

    def encode_body(self) -> bytes:
        return b""

    @classmethod
    def decode_body(cls, body: bytes) -> HelloRequest:
        _expect_size(cls, body)
        return cls()


@dataclass(frozen=True, slots=True)
class Hello:
    """Device → host: firmware version, capabilities and sensor counts.

    Sent once at boot, unprompted, and in answer to every :class:`HelloRequest`.
    """

    TYPE: ClassVar[int] = TYPE_HELLO
    BODY_SIZE: ClassVar[int] = 6
    _FORMAT: ClassVar[struct.Struct] = struct.Struct("<BBHBB")

    fw_major: int
    fw_minor: int
    capabilities: int
    light_count: int = V1_LIGHT_CHANNELS
    range_count: int = V1_RANGE_CHANNELS

    def __post_init__(self) -> None:
        _check_range("fw_major", self.fw_major, 0, 0xFF)
        _check_range("fw_minor", self.fw_minor, 0, 0xFF)
        _check_range("capabilities", self.capabilities, 0, 0xFFFF)
        _check_range("light_count", self.light_count, 0, 0xFF)
        _check_range("range_count", self.range_count, 0, 0xFF)

    @property
    def has_encoder(self) -> bool:
        return bool(self.capabilities & CAP_ENCODER)

    @property
    def has_motor_timeout(self) -> bool:
        return bool(self.capabilities & CAP_MOTOR_TIMEOUT)

    def encode_body(self) -> bytes:
        return self._FORMAT.pack(
            self.fw_major, self.fw_minor, self.capabilities, self.light_count, self.range_count
        )

    @classmethod
    def decode_body(cls, body: bytes) -> Hello:
        _expect_size(cls, body)
        return cls(*cls._FORMAT.unpack(body))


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
        _check_range("report_period_ms", self.report_period_ms, 0, 0xFFFF)
        _check_range("motor_timeout_ms", self.motor_timeout_ms, 0, 0xFFFF)

    def encode_body(self) -> bytes:
        return self._FORMAT.pack(self.report_period_ms, self.motor_timeout_ms)

    @classmethod
    def decode_body(cls, body: bytes) -> Config:
        _expect_size(cls, body)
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
        _check_range("left", self.left, -0x8000, 0x7FFF)
        _check_range("right", self.right, -0x8000, 0x7FFF)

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
        _expect_size(cls, body)
        return cls(*cls._FORMAT.unpack(body))


class StatusFlags:
    """What a SENSORS frame's ``flags`` byte says (both protocol versions)."""

    __slots__ = ()
    flags: int

    @property
    def motors_stopped_by_timeout(self) -> bool:
        return bool(self.flags & FLAG_MOTOR_TIMEOUT)

    @property
    def configured(self) -> bool:
        return bool(self.flags & FLAG_CONFIGURED)

    @property
    def motor_active(self) -> bool:
        return bool(self.flags & FLAG_MOTOR_ACTIVE)


@dataclass(frozen=True, slots=True)
class Sensors(StatusFlags):
    """Device → host, every report period: one snapshot of every sensor.

    ``light`` and ``range`` are raw 10-bit ADC counts (``0..1023``); ``encoder`` is the signed
    running tick count of the passive wheel; ``device_time_ms`` wraps after about 49.7 days.
    """

    TYPE: ClassVar[int] = TYPE_SENSORS
    BODY_SIZE: ClassVar[int] = 21
    _FORMAT: ClassVar[struct.Struct] = struct.Struct("<I4H2HiB")

    device_time_ms: int
    light: tuple[int, int, int, int]
    range: tuple[int, int]
    encoder: int
    flags: int

    def __post_init__(self) -> None:
        _check_range("device_time_ms", self.device_time_ms, 0, 0xFFFFFFFF)
        if len(self.light) != V1_LIGHT_CHANNELS or len(self.range) != V1_RANGE_CHANNELS:
            raise ValueError(
                f"SENSORS carries {V1_LIGHT_CHANNELS} light and {V1_RANGE_CHANNELS} range values"
            )
        for value in (*self.light, *self.range):
            _check_range("sensor reading", value, 0, 0xFFFF)
        _check_range("encoder", self.encoder, -0x80000000, 0x7FFFFFFF)
        _check_range("flags", self.flags, 0, 0xFF)

    def encode_body(self) -> bytes:
        return self._FORMAT.pack(
            self.device_time_ms, *self.light, *self.range, self.encoder, self.flags
        )

    @classmethod
    def decode_body(cls, body: bytes) -> Sensors:
        _expect_size(cls, body)
        t, l0, l1, l2, l3, r0, r1, encoder, flags = cls._FORMAT.unpack(body)
        return cls(t, (l0, l1, l2, l3), (r0, r1), encoder, flags)


@dataclass(frozen=True, slots=True)
class Ack:
    """Device → host: the frame of type ``acked_type`` was received and applied (CONFIG)."""

    TYPE: ClassVar[int] = TYPE_ACK
    BODY_SIZE: ClassVar[int] = 1

    acked_type: int

    def __post_init__(self) -> None:
        _check_range("acked_type", self.acked_type, 0, 0xFF)

    def encode_body(self) -> bytes:
        return bytes((self.acked_type,))

    @classmethod
    def decode_body(cls, body: bytes) -> Ack:
        _expect_size(cls, body)
        return cls(body[0])


Message: TypeAlias = HelloRequest | Hello | Config | Motor | Sensors | Ack
"""Every message of protocol v1."""

_MessageClass: TypeAlias = (
    type[HelloRequest] | type[Hello] | type[Config] | type[Motor] | type[Sensors] | type[Ack]
)

# HELLO is the one type whose body length tells request (empty) from answer.
_BY_TYPE_AND_SIZE: dict[tuple[int, int], _MessageClass] = {
    (c.TYPE, c.BODY_SIZE): c for c in (HelloRequest, Hello, Config, Motor, Sensors, Ack)
}
_KNOWN_TYPES = frozenset(t for t, _ in _BY_TYPE_AND_SIZE)


def _expect_size(cls: _MessageClass, body: bytes) -> None:
    if len(body) != cls.BODY_SIZE:
        raise LengthError(f"{cls.__name__} body is {cls.BODY_SIZE} bytes, got {len(body)}")


@dataclass(frozen=True, slots=True)
class Frame:
    """One good frame: its sequence number and the message it carried."""

    seq: int
    message: Message


def encode_packet(msg: Message, seq: int) -> bytes:
    """The raw packet ``type | seq | body | crc`` (before COBS); ``seq`` is taken mod 256."""
    head = bytes((msg.TYPE, seq & 0xFF)) + msg.encode_body()
    return head + crc16(head).to_bytes(CRC_SIZE, "little")


def encode_frame(msg: Message, seq: int) -> bytes:
    """The bytes to write for ``msg``: COBS-encoded packet plus the ``0x00`` delimiter.

    >>> encode_frame(HelloRequest(), seq=0).hex()
    '0201033e2e00'
    """
    return cobs_encode(encode_packet(msg, seq)) + DELIMITER


def decode_packet(packet: bytes) -> Frame:
    """Check and parse one decoded packet; raise a :class:`ProtocolError` subclass."""
    if not HEADER_SIZE + CRC_SIZE <= len(packet) <= MAX_PACKET:
        raise LengthError(f"packet of {len(packet)} bytes is outside 4..{MAX_PACKET}")
    head = packet[:-CRC_SIZE]
    if crc16(head) != int.from_bytes(packet[-CRC_SIZE:], "little"):
        raise CrcError("CRC mismatch")
    msg_type = head[0]
    cls = _BY_TYPE_AND_SIZE.get((msg_type, len(head) - HEADER_SIZE))
    if cls is None:
        if msg_type in _KNOWN_TYPES:
            raise LengthError(f"type 0x{msg_type:02x} with a {len(head) - HEADER_SIZE}-byte body")
        raise UnknownTypeError(f"unknown message type 0x{msg_type:02x}")
    return Frame(head[1], cls.decode_body(head[HEADER_SIZE:]))


def decode_frame(frame: bytes) -> Frame:
    """Decode one frame's COBS bytes (a trailing delimiter is allowed) into a :class:`Frame`."""
    if frame.endswith(DELIMITER):
        frame = frame[:-1]
    if len(frame) > MAX_FRAME:
        raise LengthError(f"frame of {len(frame)} bytes exceeds MAX_FRAME={MAX_FRAME}")
    return decode_packet(cobs_decode(frame))


_ERROR_COUNTER: dict[type[ProtocolError], str] = {
    CobsError: "cobs_errors",
    CrcError: "crc_errors",
    LengthError: "length_errors",
    UnknownTypeError: "unknown_types",
}


FrameT = TypeVar("FrameT")


class StreamDecoder(Generic[FrameT]):
    """Streaming receiver: feed it whatever the port gave, get back the good frames.

    Subclasses say how one run between delimiters becomes a frame (:meth:`_decode_run`) and
    how long a run may be (:attr:`max_frame`); :class:`FrameDecoder` is protocol v1's.

    It never raises on its input. Every non-empty run of bytes between delimiters is either a
    good frame (``frames_ok``) or counted once under exactly one error counter and dropped;
    empty runs (two delimiters in a row) are legal padding and not counted. Memory is bounded
    by :attr:`max_frame`: a longer run is counted as ``oversize`` and skipped up to the next
    delimiter without being buffered.

    ``resyncs`` counts how often the stream lost sync: a run of one or more bad frames with no
    good frame between them counts once. ``seq_gaps`` adds up the sequence numbers missing
    between consecutive good frames, mod 256 (a repeated number counts as 255 missing); the
    first good frame, and the first after :meth:`reset`, sets the baseline.
    """

    #: Most encoded bytes buffered before a delimiter; longer runs are skipped.
    max_frame: ClassVar[int] = MAX_FRAME

    COUNTERS: ClassVar[tuple[str, ...]] = (
        "frames_ok",
        "crc_errors",
        "cobs_errors",
        "length_errors",
        "unknown_types",
        "oversize",
        "resyncs",
        "seq_gaps",
    )

    def __init__(self) -> None:
        self.frames_ok = 0
        self.crc_errors = 0
        self.cobs_errors = 0
        self.length_errors = 0
        self.unknown_types = 0
        self.oversize = 0
        self.resyncs = 0
        self.seq_gaps = 0
        self._buf = bytearray()
        self._discarding = False
        self._in_sync = True
        self._last_seq: int | None = None

    def counters(self) -> dict[str, int]:
        """A snapshot of every counter, by name."""
        return {name: getattr(self, name) for name in self.COUNTERS}

    @property
    def errors(self) -> int:
        """Bad frames dropped so far, of every kind."""
        return (
            self.crc_errors
            + self.cobs_errors
            + self.length_errors
            + self.unknown_types
            + self.oversize
        )

    @property
    def buffered(self) -> int:
        """Bytes held for a frame whose delimiter has not arrived yet (at most ``max_frame``)."""
        return len(self._buf)

    def reset(self) -> None:
        """Forget any partial frame and the sequence baseline (after a reconnect); keep counts."""
        self._buf.clear()
        self._discarding = False
        self._last_seq = None

    def feed(self, data: bytes | bytearray | memoryview) -> list[FrameT]:
        """Take the next bytes from the stream; return the good frames they completed."""
        frames: list[FrameT] = []
        chunk = data if isinstance(data, bytes) else bytes(data)
        if DELIMITER not in chunk:
            self._append_partial(chunk)
            return frames
        runs = chunk.split(DELIMITER)
        first = runs[0]
        if self._discarding:
            self._discarding = False  # the oversize run ends here and was counted already
        elif self._buf:
            if len(self._buf) + len(first) > self.max_frame:
                self._bad("oversize")
            else:
                self._buf += first
                self._handle_run(bytes(self._buf), frames)
        elif first:
            self._handle_run(first, frames)
        self._buf.clear()
        for run in runs[1:-1]:
            if run:
                self._handle_run(run, frames)
        self._append_partial(runs[-1])
        return frames

    def _append_partial(self, data: bytes) -> None:
        if self._discarding or not data:
            return
        if len(self._buf) + len(data) > self.max_frame:
            self._bad("oversize")
            self._buf.clear()
            self._discarding = True
        else:
            self._buf += data

    def _decode_run(self, run: bytes) -> FrameT:
        """One run's frame; raise a :class:`ProtocolError` subclass when it is not one."""
        raise NotImplementedError

    def _seq(self, frame: FrameT) -> int:
        raise NotImplementedError

    def _handle_run(self, run: bytes, frames: list[FrameT]) -> None:
        if len(run) > self.max_frame:
            self._bad("oversize")
            return
        try:
            frame = self._decode_run(run)
        except ProtocolError as error:
            self._bad(_ERROR_COUNTER[type(error)])
            return
        self.frames_ok += 1
        self._in_sync = True
        seq = self._seq(frame)
        if self._last_seq is not None:
            self.seq_gaps += (seq - self._last_seq - 1) & 0xFF
        self._last_seq = seq
        frames.append(frame)

    def _bad(self, counter: str) -> None:
        setattr(self, counter, getattr(self, counter) + 1)
        if self._in_sync:
            self.resyncs += 1
            self._in_sync = False


class FrameDecoder(StreamDecoder[Frame]):
    """Protocol v1's streaming receiver (see :class:`StreamDecoder`).

    >>> decoder = FrameDecoder()
    >>> decoder.feed(b"garbage\\x00" + encode_frame(Ack(TYPE_CONFIG), seq=3))
    [Frame(seq=3, message=Ack(acked_type=2))]
    >>> decoder.cobs_errors, decoder.resyncs
    (1, 1)
    """

    def _decode_run(self, run: bytes) -> Frame:
        return decode_packet(cobs_decode(run))

    def _seq(self, frame: Frame) -> int:
        return frame.seq
