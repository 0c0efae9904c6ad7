"""Wire protocol v2: a self-describing device, so any robot file can run on hardware.

v2 keeps v1's framing (COBS, ``type | seq | body | crc``, CRC-16/CCITT-FALSE, ``0x00``
delimiter; see :mod:`subsume.backends.serial.protocol`) and v1's CONFIG, MOTOR and ACK
messages byte for byte. What changes:

* The device answers a HELLO request with its **manifest** (:class:`Manifest`): protocol
  version, firmware id, every sensor channel (name, kind, count, wire encoding, unit, scale,
  sample rate), the motor channels and their range, its capabilities and motor timeout, and a
  CRC-32 of all of it. A manifest longer than one frame travels as numbered MANIFEST parts.
* SENSORS frames (:class:`Sensors`) carry ``device_time_ms``, ``flags`` and then every
  channel's raw values in manifest order, packed as the manifest says
  (:class:`ReadingsLayout`): their length follows from the manifest, not from the protocol.
* Frames may be longer: :data:`MAX_PACKET` is 128 bytes (v1: 64), for the manifest parts and
  for robots with many channels.

The host builds the manifest it expects from the robot file (:func:`manifest_for`, through
each sensor kind's ``wire()``) and drives only when the device's manifest agrees
(:func:`compare`). ``docs/serial-protocol.md`` describes every byte.

Example::

    >>> bump = SensorChannel("bump", "bump", "bits", 2, "switch", 1.0, 20.0)
    >>> manifest = Manifest("wallfollower", (bump,))
    >>> parts = manifest.parts()
    >>> assembler = ManifestAssembler()
    >>> [assembler.add(p) for p in parts][-1] == manifest
    True
"""

from __future__ import annotations

import math
import struct
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, ClassVar, TypeAlias, cast

from subsume.backends.serial.protocol import (
    CRC_SIZE,
    DELIMITER,
    HEADER_SIZE,
    MOTOR_SCALE,
    TYPE_ACK,
    TYPE_CONFIG,
    TYPE_HELLO,
    TYPE_MOTOR,
    Ack,
    Config,
    CrcError,
    HelloRequest,
    LengthError,
    Motor,
    ProtocolError,
    StatusFlags,
    StreamDecoder,
    UnknownTypeError,
    cobs_decode,
    cobs_encode,
    crc16,
)
from subsume.backends.serial.protocol import Hello as HelloV1
from subsume.sensors.base import WireEncoding, WireFormat

if TYPE_CHECKING:
    from subsume.config.robot import RobotConfig

__all__ = [
    "CAP_CONFIG",
    "CAP_MOTOR_TIMEOUT",
    "MAX_FRAME",
    "MAX_PACKET",
    "PROTOCOL_VERSION",
    "Frame",
    "FrameDecoder",
    "Manifest",
    "ManifestAssembler",
    "ManifestError",
    "ManifestPart",
    "ReadingsLayout",
    "SensorChannel",
    "Sensors",
    "compare",
    "encode_frame",
    "manifest_for",
]

PROTOCOL_VERSION = 2

MAX_PACKET = 128
"""Largest decoded packet (type, seq, body and CRC) either side may send, in bytes (v1: 64)."""
MAX_FRAME = 144
"""Most encoded bytes a receiver buffers before a delimiter: ``MAX_PACKET + 1`` plus margin."""
MANIFEST_CHUNK = 96
"""Manifest bytes per MANIFEST part (the last part may be shorter)."""
MAX_READINGS = MAX_PACKET - HEADER_SIZE - CRC_SIZE - 5
"""Most bytes of packed readings one SENSORS frame can carry (after time and flags)."""

TYPE_MANIFEST = 0x06
TYPE_SENSORS = 0x07

CAP_MOTOR_TIMEOUT = 1 << 0
"""Manifest capability: the device stops the motors when MOTOR frames stop arriving."""
CAP_CONFIG = 1 << 1
"""Manifest capability: the device applies CONFIG (report period, motor timeout)."""

#: Wire encodings by code, in manifest order; the code is the index.
ENCODINGS: tuple[WireEncoding, ...] = ("u8", "u16", "i16", "u32", "i32", "bits")
_STRUCT_CHAR = {"u8": "B", "u16": "H", "i16": "h", "u32": "I", "i32": "i"}
_RANGE = {
    "u8": (0, 0xFF),
    "u16": (0, 0xFFFF),
    "i16": (-0x8000, 0x7FFF),
    "u32": (0, 0xFFFFFFFF),
    "i32": (-0x80000000, 0x7FFFFFFF),
    "bits": (0, 1),
}
#: Names, kinds, units and the firmware id are short ASCII strings.
MAX_NAME = 32


class ManifestError(ProtocolError):
    """A manifest's bytes are not a valid protocol v2 manifest."""


@dataclass(frozen=True, slots=True)
class SensorChannel:
    """One robot sensor as the device reports it: ``count`` raw values of ``encoding``."""

    name: str
    kind: str
    encoding: WireEncoding
    count: int
    unit: str
    scale: float
    rate_hz: float

    def __post_init__(self) -> None:
        # The wire carries scale and rate as float32: hold what the wire holds, so a manifest
        # equals itself after a round trip.
        for name in ("scale", "rate_hz"):
            object.__setattr__(self, name, _f32(getattr(self, name)))

    @property
    def wire(self) -> WireFormat:
        return WireFormat(self.encoding, self.count, self.unit, self.scale)


@dataclass(frozen=True, slots=True)
class Manifest:
    """What a v2 device says it is: see the module docstring and ``docs/serial-protocol.md``."""

    firmware_id: str
    sensors: tuple[SensorChannel, ...]
    fw_version: tuple[int, int] = (2, 0)
    motor_channels: int = 2
    motor_min: int = -MOTOR_SCALE
    motor_max: int = MOTOR_SCALE
    capabilities: int = CAP_MOTOR_TIMEOUT | CAP_CONFIG
    motor_timeout_ms: int = 250
    protocol_version: int = PROTOCOL_VERSION
    _encoded: bytes = field(default=b"", init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_encoded", self._encode())

    @property
    def readings_size(self) -> int:
        """Bytes of packed readings in each SENSORS frame."""
        return sum(ch.wire.size_bytes for ch in self.sensors)

    @property
    def hash(self) -> int:
        """CRC-32 of the manifest's bytes (its last four bytes on the wire)."""
        return int.from_bytes(self._encoded[-4:], "little")

    def encode(self) -> bytes:
        """The manifest's bytes, its CRC-32 last."""
        return self._encoded

    def _encode(self) -> bytes:
        out = bytearray()
        major, minor = self.fw_version
        out += struct.pack("<BBB", self.protocol_version, major, minor)
        out += _text(self.firmware_id, "firmware id")
        out += struct.pack(
            "<HHBhhB",
            self.capabilities,
            self.motor_timeout_ms,
            self.motor_channels,
            self.motor_min,
            self.motor_max,
            len(self.sensors),
        )
        for ch in self.sensors:
            if not 1 <= ch.count <= 0xFF:
                raise ValueError(f"sensor '{ch.name}' has {ch.count} values; 1..255 fit")
            out += _text(ch.name, "sensor name") + _text(ch.kind, "sensor kind")
            out += struct.pack("<BB", ENCODINGS.index(ch.encoding), ch.count)
            out += _text(ch.unit, "unit") + struct.pack("<ff", ch.scale, ch.rate_hz)
        out += zlib.crc32(out).to_bytes(4, "little")
        return bytes(out)

    @classmethod
    def decode(cls, data: bytes) -> Manifest:
        """Parse and check a manifest's bytes; raise :class:`ManifestError`."""
        if len(data) < 4 or zlib.crc32(data[:-4]) != int.from_bytes(data[-4:], "little"):
            raise ManifestError("manifest hash does not match its contents")
        reader = _Reader(data[:-4])
        try:
            version, major, minor = reader.unpack("<BBB")
            firmware_id = reader.text()
            caps, timeout, channels, lo, hi, n = reader.unpack("<HHBhhB")
            sensors = []
            for _ in range(n):
                name, kind = reader.text(), reader.text()
                code, count = reader.unpack("<BB")
                unit = reader.text()
                scale, rate = reader.unpack("<ff")
                if code >= len(ENCODINGS):
                    raise ManifestError(f"sensor '{name}' has unknown encoding code {code}")
                sensors.append(SensorChannel(name, kind, ENCODINGS[code], count, unit, scale, rate))
        except struct.error:
            raise ManifestError("manifest ends in the middle of a field") from None
        if reader.left:
            raise ManifestError(f"{reader.left} bytes after the last sensor of the manifest")
        try:
            return cls(
                firmware_id,
                tuple(sensors),
                (major, minor),
                channels,
                lo,
                hi,
                caps,
                timeout,
                version,
            )
        except ValueError as exc:  # a field this host cannot hold (a name too long, no values)
            raise ManifestError(str(exc)) from None

    def parts(self) -> list[ManifestPart]:
        """The MANIFEST frames that carry this manifest, in order."""
        data = self._encoded
        chunks = [data[i : i + MANIFEST_CHUNK] for i in range(0, len(data), MANIFEST_CHUNK)]
        if len(chunks) > 0xFF:
            raise ValueError("the manifest is too long for 255 MANIFEST parts")
        return [ManifestPart(i, len(chunks), c) for i, c in enumerate(chunks)]

    def describe(self) -> list[str]:
        """The manifest for people, one line per item (``subsume check --device``)."""
        major, minor = self.fw_version
        caps = [n for bit, n in _CAP_NAMES.items() if self.capabilities & bit] or ["none"]
        lines = [
            f"protocol v{self.protocol_version}, firmware '{self.firmware_id}'"
            f" {major}.{minor}, manifest hash {self.hash:08x}",
            f"motor: {self.motor_channels} channels, {self.motor_min}..{self.motor_max}",
            f"capabilities: {', '.join(caps)}; motor timeout {self.motor_timeout_ms} ms",
        ]
        for ch in self.sensors:
            lines.append(
                f"sensor '{ch.name}': {ch.count} x {ch.kind}, {ch.encoding}"
                f" ({ch.unit} x {ch.scale:.6g}), {ch.rate_hz:g} Hz"
            )
        return lines


_CAP_NAMES = {CAP_MOTOR_TIMEOUT: "motor timeout", CAP_CONFIG: "config"}


def _f32(value: float) -> float:
    return float(struct.unpack("<f", struct.pack("<f", value))[0])


def _text(value: str, what: str) -> bytes:
    data = value.encode("ascii", "replace")
    if len(data) > MAX_NAME:
        raise ValueError(f"{what} '{value}' is longer than {MAX_NAME} characters")
    return bytes((len(data),)) + data


class _Reader:
    __slots__ = ("_data", "_pos")

    def __init__(self, data: bytes) -> None:
        self._data = data
        self._pos = 0

    @property
    def left(self) -> int:
        return len(self._data) - self._pos

    def unpack(self, fmt: str) -> tuple[int, ...]:
        values = struct.unpack_from(fmt, self._data, self._pos)
        self._pos += struct.calcsize(fmt)
        return cast(tuple[int, ...], values)

    def text(self) -> str:
        (n,) = self.unpack("<B")
        if n > self.left:
            raise struct.error("short text")
        raw = self._data[self._pos : self._pos + n]
        self._pos += n
        return raw.decode("ascii", "replace")


def manifest_for(
    config: RobotConfig,
    *,
    firmware_id: str | None = None,
    motor_timeout_ms: int = 250,
) -> Manifest:
    """The manifest a device running ``config``'s robot reports, from each kind's ``wire()``.

    The host compares the device's manifest with this one; the emulator and generated
    firmware report it. Raises ValueError when the readings do not fit one SENSORS frame.
    """
    sensors = []
    for name, cfg in config.sensors.items():
        wire = cfg.wire()
        sensors.append(
            SensorChannel(
                name, cfg.kind, wire.encoding, wire.count, wire.unit, wire.scale, cfg.rate_hz
            )
        )
    manifest = Manifest(
        firmware_id if firmware_id is not None else config.robot[:MAX_NAME],
        tuple(sensors),
        motor_timeout_ms=motor_timeout_ms,
    )
    if manifest.readings_size > MAX_READINGS:
        raise ValueError(
            f"robot '{config.robot}' needs {manifest.readings_size} bytes of readings per"
            f" SENSORS frame, but protocol v2 carries {MAX_READINGS}"
        )
    return manifest


def _plural(kind: str, n: int) -> str:
    noun = kind.replace("_", " ")
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


def compare(expected: Manifest, device: Manifest) -> list[str]:
    """One line per way the device differs from the robot file; empty when they agree.

    >>> compare(Manifest("a", ()), Manifest("b", (), motor_channels=1))
    ['motor: file drives 2 channels, device reports 1']
    """
    out: list[str] = []
    if device.protocol_version != expected.protocol_version:
        out.append(
            f"protocol: host speaks v{expected.protocol_version},"
            f" device reports v{device.protocol_version}"
        )
    if device.motor_channels != expected.motor_channels:
        out.append(
            f"motor: file drives {expected.motor_channels} channels,"
            f" device reports {device.motor_channels}"
        )
    if (device.motor_min, device.motor_max) != (expected.motor_min, expected.motor_max):
        out.append(
            f"motor: host sends {expected.motor_min}..{expected.motor_max},"
            f" device takes {device.motor_min}..{device.motor_max}"
        )
    if not device.capabilities & CAP_MOTOR_TIMEOUT:
        out.append("capabilities: device has no motor timeout; the host drives only with one")
    if not device.capabilities & CAP_CONFIG:
        out.append("capabilities: device does not take CONFIG; the host must set its period")
    have = {ch.name: ch for ch in device.sensors}
    for want in expected.sensors:
        name = want.name
        got = have.pop(name, None)
        if got is None:
            out.append(
                f"sensor '{name}': file has {_plural(want.kind, want.count)}, device reports none"
            )
            continue
        if got.kind != want.kind:
            out.append(f"sensor '{name}': file has kind {want.kind}, device reports {got.kind}")
            continue
        if got.count != want.count:
            out.append(
                f"sensor '{name}': file has {_plural(want.kind, want.count)},"
                f" device reports {got.count}"
            )
        if got.encoding != want.encoding:
            out.append(f"sensor '{name}': file reads {want.encoding}, device sends {got.encoding}")
        if got.unit != want.unit:
            out.append(f"sensor '{name}': file counts {want.unit}, device sends {got.unit}")
        if not math.isclose(got.scale, want.scale, rel_tol=1e-6, abs_tol=1e-12):
            out.append(
                f"sensor '{name}': file scales raw by {want.scale:.6g}, device by {got.scale:.6g}"
            )
        if got.rate_hz < want.rate_hz * (1 - 1e-6):
            out.append(
                f"sensor '{name}': file reads it at {want.rate_hz:g} Hz,"
                f" device samples it at {got.rate_hz:g} Hz"
            )
    order = [ch.name for ch in device.sensors if ch.name in {w.name for w in expected.sensors}]
    if not out and order != [w.name for w in expected.sensors]:
        out.append(
            "sensors: device sends them in the order "
            + ", ".join(order)
            + "; the file lists "
            + ", ".join(w.name for w in expected.sensors)
        )
    for name, got in have.items():
        out.append(
            f"sensor '{name}': device reports {_plural(got.kind, got.count)}, the file has none"
        )
    return out


class ReadingsLayout:
    """Packs and unpacks the readings of a SENSORS frame, channel by channel, per manifest.

    >>> layout = ReadingsLayout([SensorChannel("b", "bump", "bits", 2, "switch", 1.0, 20.0)])
    >>> layout.unpack(layout.pack([(1, 0)]))
    [(1, 0)]
    """

    __slots__ = ("_bits", "_ranges", "_spans", "_struct", "size")

    def __init__(self, channels: Sequence[SensorChannel]) -> None:
        fmt = "<"
        spans: list[tuple[int, int]] = []
        bits: list[int] = []
        index = 0
        for ch in channels:
            if ch.encoding == "bits":
                n = (ch.count + 7) // 8
                fmt += "B" * n
                bits.append(ch.count)
            else:
                n = ch.count
                fmt += _STRUCT_CHAR[ch.encoding] * n
                bits.append(0)
            spans.append((index, index + n))
            index += n
        self._struct = struct.Struct(fmt)
        self._spans = spans
        self._bits = bits
        self.size = self._struct.size
        self._ranges = [_RANGE[ch.encoding] for ch in channels]

    def unpack(self, data: bytes) -> list[tuple[int, ...]]:
        """Each channel's raw values; raise :class:`LengthError` when the size is wrong."""
        if len(data) != self.size:
            raise LengthError(
                f"SENSORS readings are {len(data)} bytes, the manifest says {self.size}"
            )
        flat = self._struct.unpack(data)
        out: list[tuple[int, ...]] = []
        for (lo, hi), nbits in zip(self._spans, self._bits, strict=True):
            if nbits:
                raw = flat[lo:hi]
                out.append(tuple((raw[i >> 3] >> (i & 7)) & 1 for i in range(nbits)))
            else:
                out.append(flat[lo:hi])
        return out

    def pack(self, raws: Sequence[Sequence[int]]) -> bytes:
        """Channel values to bytes: signed counters wrap like C integers, others saturate."""
        flat: list[int] = []
        for (lo, hi), nbits, (vmin, vmax), raw in zip(
            self._spans, self._bits, self._ranges, raws, strict=True
        ):
            if nbits:
                packed = [0] * (hi - lo)
                for i, v in enumerate(raw[:nbits]):
                    if v:
                        packed[i >> 3] |= 1 << (i & 7)
                flat += packed
                continue
            span = vmax - vmin + 1
            wraps = span >= 0x100000000
            for v in raw[: hi - lo]:
                value = int(v)
                # Counters (32-bit) wrap as the C integer would; ADC-like values saturate.
                flat.append((value - vmin) % span + vmin if wraps else min(max(value, vmin), vmax))
        return self._struct.pack(*flat)


def _check(name: str, value: int, lo: int, hi: int) -> None:
    if not lo <= value <= hi:
        raise ValueError(f"{name} must be in {lo}..{hi}, got {value}")


@dataclass(frozen=True, slots=True)
class ManifestPart:
    """Device → host: part ``index`` of ``total`` of the manifest's bytes (the v2 HELLO)."""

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


class ManifestAssembler:
    """Joins MANIFEST parts into a :class:`Manifest`; part 0 starts afresh, a gap drops it."""

    __slots__ = ("_chunks", "_total")

    def __init__(self) -> None:
        self._chunks: list[bytes] = []
        self._total = 0

    def add(self, part: ManifestPart) -> Manifest | None:
        """The manifest once its last part came, else None; raise :class:`ManifestError`."""
        if part.index == 0:
            self._chunks, self._total = [], part.total
        if part.index != len(self._chunks) or part.total != self._total:
            self._chunks, self._total = [], 0
            return None
        self._chunks.append(part.chunk)
        if len(self._chunks) < self._total:
            return None
        data = b"".join(self._chunks)
        self._chunks, self._total = [], 0
        return Manifest.decode(data)


@dataclass(frozen=True, slots=True)
class Sensors(StatusFlags):
    """Device → host, every report period: device time, flags, then the packed readings.

    ``readings`` is laid out by the manifest; :class:`ReadingsLayout` takes it apart.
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

    def encode_body(self) -> bytes:
        return self._HEAD.pack(self.device_time_ms, self.flags) + self.readings

    @classmethod
    def decode_body(cls, body: bytes) -> Sensors:
        if len(body) < 5:
            raise LengthError(f"SENSORS body is at least 5 bytes, got {len(body)}")
        t, flags = cls._HEAD.unpack_from(body)
        return cls(t, flags, bytes(body[5:]))


Message: TypeAlias = HelloRequest | HelloV1 | ManifestPart | Config | Motor | Sensors | Ack
"""Every message a v2 link carries (a v1 HELLO only so that a v1 device can be named)."""


def _fixed(
    cls: type[HelloRequest] | type[HelloV1] | type[Config] | type[Motor] | type[Ack],
) -> Callable[[bytes], Message]:
    def decode(body: bytes) -> Message:
        if len(body) != cls.BODY_SIZE:
            raise LengthError(f"{cls.__name__} body is {cls.BODY_SIZE} bytes, got {len(body)}")
        return cls.decode_body(body)

    return decode


def _hello(body: bytes) -> Message:
    # Type 0x01 is the request (empty) both ways and a v1 device's HELLO answer (6 bytes).
    return HelloV1.decode_body(body) if body else HelloRequest()


_DECODERS: dict[int, Callable[[bytes], Message]] = {
    TYPE_HELLO: _hello,
    TYPE_CONFIG: _fixed(Config),
    TYPE_MOTOR: _fixed(Motor),
    TYPE_ACK: _fixed(Ack),
    TYPE_MANIFEST: ManifestPart.decode_body,
    TYPE_SENSORS: Sensors.decode_body,
}


@dataclass(frozen=True, slots=True)
class Frame:
    """One good v2 frame: its sequence number and the message it carried."""

    seq: int
    message: Message


def encode_frame(msg: Message, seq: int) -> bytes:
    """The bytes to write for ``msg``: COBS-encoded packet plus the ``0x00`` delimiter."""
    head = bytes((msg.TYPE, seq & 0xFF)) + msg.encode_body()
    packet = head + crc16(head).to_bytes(CRC_SIZE, "little")
    if len(packet) > MAX_PACKET:
        raise ValueError(f"a {len(packet)}-byte packet exceeds MAX_PACKET={MAX_PACKET}")
    return cobs_encode(packet) + DELIMITER


def decode_packet(packet: bytes) -> Frame:
    """Check and parse one decoded v2 packet; raise a :class:`ProtocolError` subclass."""
    if not HEADER_SIZE + CRC_SIZE <= len(packet) <= MAX_PACKET:
        raise LengthError(f"packet of {len(packet)} bytes is outside 4..{MAX_PACKET}")
    head = packet[:-CRC_SIZE]
    if crc16(head) != int.from_bytes(packet[-CRC_SIZE:], "little"):
        raise CrcError("CRC mismatch")
    decode = _DECODERS.get(head[0])
    if decode is None:
        raise UnknownTypeError(f"unknown message type 0x{head[0]:02x}")
    try:
        return Frame(head[1], decode(head[HEADER_SIZE:]))
    except ValueError as exc:
        if isinstance(exc, ProtocolError):
            raise
        raise LengthError(str(exc)) from None


class FrameDecoder(StreamDecoder[Frame]):
    """Protocol v2's streaming receiver: v1's rules (never raises, counts, resynchronises)
    with v2's message types and :data:`MAX_FRAME`.

    >>> decoder = FrameDecoder()
    >>> decoder.feed(b"junk\\x00" + encode_frame(Sensors(5, 2, b"\\x01\\x02"), seq=9))
    [Frame(seq=9, message=Sensors(device_time_ms=5, flags=2, readings=b'\\x01\\x02'))]
    """

    max_frame: ClassVar[int] = MAX_FRAME

    def _decode_run(self, run: bytes) -> Frame:
        return decode_packet(cobs_decode(run))

    def _seq(self, frame: Frame) -> int:
        return frame.seq
