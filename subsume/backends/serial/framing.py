"""The framing of the serial link: COBS, CRC-16 and a streaming receiver that never raises.

A frame on the wire is a COBS-encoded *packet* followed by one ``0x00`` delimiter::

    packet = type:u8 | seq:u8 | body | crc:u16

``crc`` is CRC-16/CCITT-FALSE over ``type | seq | body``, little-endian like every other
multi-byte field (``docs/serial-protocol.md``, section 2). This module knows nothing of the
messages a body holds: :mod:`subsume.backends.serial.protocol` does.

>>> wire = encode_packet(0x05, 3, b"\\x02")
>>> wire.hex()
'060503027d5200'
>>> split_packet(cobs_decode(wire[:-1]))
(5, 3, b'\\x02')

It uses the standard library only, so it can be imported without pyserial.
"""

from __future__ import annotations

import binascii
from typing import ClassVar, Generic, TypeVar

__all__ = [
    "CRC_SIZE",
    "DELIMITER",
    "HEADER_SIZE",
    "MAX_FRAME",
    "MAX_PACKET",
    "CobsError",
    "CrcError",
    "LengthError",
    "ProtocolError",
    "StreamDecoder",
    "UnknownTypeError",
    "cobs_decode",
    "cobs_encode",
    "crc16",
    "encode_packet",
    "split_packet",
]

DELIMITER = b"\x00"
HEADER_SIZE = 2  # type, seq
CRC_SIZE = 2
CRC_INIT = 0xFFFF

MAX_PACKET = 128
"""Largest decoded packet (type, seq, body and CRC) either side may send, in bytes."""
MAX_FRAME = 144
"""Most encoded bytes a receiver buffers before a delimiter.

The largest legal packet encodes to ``MAX_PACKET + 1`` = 129 bytes; the margin leaves room
for future messages without changing receivers. Longer runs are discarded up to the next
``0x00``.
"""


class ProtocolError(ValueError):
    """A packet or frame is not valid on this link."""


class CobsError(ProtocolError):
    """The bytes between two delimiters are not valid COBS."""


class CrcError(ProtocolError):
    """The packet's CRC does not match its contents."""


class LengthError(ProtocolError):
    """The packet is too short or too long, or its body has the wrong length for its type."""


class UnknownTypeError(ProtocolError):
    """The packet's type byte names no message of the protocol."""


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


def encode_packet(msg_type: int, seq: int, body: bytes) -> bytes:
    """The bytes to write: ``type | seq | body | crc``, COBS-encoded, then the delimiter.

    ``seq`` is taken mod 256; a packet longer than :data:`MAX_PACKET` raises ValueError.
    """
    head = bytes((msg_type, seq & 0xFF)) + body
    packet = head + crc16(head).to_bytes(CRC_SIZE, "little")
    if len(packet) > MAX_PACKET:
        raise ValueError(f"a {len(packet)}-byte packet exceeds MAX_PACKET={MAX_PACKET}")
    return cobs_encode(packet) + DELIMITER


def split_packet(packet: bytes) -> tuple[int, int, bytes]:
    """A decoded packet's ``(type, seq, body)`` after its length and CRC are checked."""
    if not HEADER_SIZE + CRC_SIZE <= len(packet) <= MAX_PACKET:
        raise LengthError(f"packet of {len(packet)} bytes is outside 4..{MAX_PACKET}")
    head = packet[:-CRC_SIZE]
    if crc16(head) != int.from_bytes(packet[-CRC_SIZE:], "little"):
        raise CrcError("CRC mismatch")
    return head[0], head[1], head[HEADER_SIZE:]


_ERROR_COUNTER: dict[type[ProtocolError], str] = {
    CobsError: "cobs_errors",
    CrcError: "crc_errors",
    LengthError: "length_errors",
    UnknownTypeError: "unknown_types",
}


FrameT = TypeVar("FrameT")


class StreamDecoder(Generic[FrameT]):
    """Streaming receiver: feed it whatever the port gave, get back the good frames.

    Subclasses say how one run between delimiters becomes a frame (:meth:`_decode_run`);
    :class:`~subsume.backends.serial.protocol.FrameDecoder` is the protocol's.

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
            self._bad(_ERROR_COUNTER.get(type(error), "length_errors"))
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
