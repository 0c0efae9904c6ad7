"""The manifest: what a protocol-v2 device says it is, so any robot file can run on hardware.

The device answers a HELLO request with its manifest (:class:`Manifest`): protocol version,
firmware id, every sensor channel (name, kind, count, wire encoding, unit, scale, sample
rate), the motor channels and their range, its capabilities and motor timeout, and a CRC-32
of all of it. A manifest longer than one frame travels as numbered MANIFEST parts
(:class:`~subsume.backends.serial.protocol.ManifestPart`). SENSORS readings are packed
channel by channel as the manifest says (:class:`ReadingsLayout`).

The host builds the manifest it expects from the robot file (:func:`manifest_for`, through
each sensor kind's ``wire()``) and drives only when the device's manifest agrees
(:func:`compare`). ``docs/serial-protocol.md``, section 5, describes every byte. Text from a
device (its firmware id, names, kinds, units) is shown escaped (:func:`shown`), so it cannot
add lines to, or hide parts of, a message.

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
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, cast

from subsume.backends.serial.framing import LengthError, ProtocolError
from subsume.backends.serial.protocol import (
    CAP_CONFIG,
    CAP_MOTOR_TIMEOUT,
    MANIFEST_CHUNK,
    MAX_READINGS,
    MOTOR_SCALE,
    PROTOCOL_VERSION,
    ManifestPart,
)
from subsume.schema.hardware import MAX_NAME
from subsume.schema.sensor import WireEncoding, WireFormat

if TYPE_CHECKING:
    from subsume.schema.robot import RobotConfig

__all__ = [
    "MANIFEST_CHUNK",
    "Manifest",
    "ManifestAssembler",
    "ManifestError",
    "ReadingsLayout",
    "SensorChannel",
    "compare",
    "manifest_for",
    "shown",
]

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


def shown(text: str) -> str:
    """Text a device sent, for a message: printable ASCII on one line.

    Backslashes, quotes and every other character (newlines, escape sequences, the
    replacement character of a non-ASCII byte) are written as escapes.

    >>> shown("ir\\nsensor 'x': fine")
    "ir\\\\nsensor \\\\'x\\\\': fine"
    """
    out: list[str] = []
    for ch in text:
        if ch in "\\'":
            out.append("\\" + ch)
        elif " " <= ch <= "~":
            out.append(ch)
        elif ch == "\n":
            out.append("\\n")
        else:
            code = ord(ch)
            out.append(f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}")
    return "".join(out)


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
    """What a device says it is: see the module docstring and ``docs/serial-protocol.md``."""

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
                raise ValueError(f"sensor '{shown(ch.name)}' has {ch.count} values; 1..255 fit")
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
                    raise ManifestError(f"sensor '{shown(name)}' has unknown encoding code {code}")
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
            f"protocol v{self.protocol_version}, firmware '{shown(self.firmware_id)}'"
            f" {major}.{minor}, manifest hash {self.hash:08x}",
            f"motor: {self.motor_channels} channels, {self.motor_min}..{self.motor_max}",
            f"capabilities: {', '.join(caps)}; motor timeout {self.motor_timeout_ms} ms",
        ]
        for ch in self.sensors:
            lines.append(
                f"sensor '{shown(ch.name)}': {ch.count} x {shown(ch.kind)}, {ch.encoding}"
                f" ({shown(ch.unit)} x {ch.scale:.6g}), {ch.rate_hz:g} Hz"
            )
        return lines


_CAP_NAMES = {CAP_MOTOR_TIMEOUT: "motor timeout", CAP_CONFIG: "config"}


def _f32(value: float) -> float:
    return float(struct.unpack("<f", struct.pack("<f", value))[0])


def _text(value: str, what: str) -> bytes:
    data = value.encode("ascii", "replace")
    if len(data) > MAX_NAME:
        raise ValueError(f"{what} '{shown(value)}' is longer than {MAX_NAME} characters")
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
        got = have.pop(want.name, None)
        name, kind = shown(want.name), shown(want.kind)
        if got is None:
            out.append(
                f"sensor '{name}': file has {_plural(kind, want.count)}, device reports none"
            )
            continue
        if got.kind != want.kind:
            out.append(f"sensor '{name}': file has kind {kind}, device reports {shown(got.kind)}")
            continue
        if got.count != want.count:
            out.append(
                f"sensor '{name}': file has {_plural(kind, want.count)}, device reports {got.count}"
            )
        if got.encoding != want.encoding:
            out.append(f"sensor '{name}': file reads {want.encoding}, device sends {got.encoding}")
        if got.unit != want.unit:
            out.append(
                f"sensor '{name}': file counts {shown(want.unit)}, device sends {shown(got.unit)}"
            )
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
            + ", ".join(shown(n) for n in order)
            + "; the file lists "
            + ", ".join(shown(w.name) for w in expected.sensors)
        )
    for name, got in have.items():
        out.append(
            f"sensor '{shown(name)}': device reports {_plural(shown(got.kind), got.count)},"
            " the file has none"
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
