"""The host's side of the Firmata link: pyfirmata2's board, started and read our way.

pyfirmata2 parses the protocol, dispatches each message to its handlers and writes pin modes,
PWM duties and digital outputs; this module changes three things about how it starts and
reads, each for a reason:

* ``Board.__init__`` waits a fixed 5 s (for an Uno's reset on open) and then reads the
  capability reply by patterns that StandardFirmata 2.5 no longer matches (its pull-up mode
  sits between input and output); :func:`connect` instead asks for the protocol version, the
  firmware, the capabilities and the analog mapping and waits for the replies themselves,
  up to a deadline, and builds the board's layout from them;
* the library keeps its handler table on the class, shared by every board in a process; each
  board here gets its own;
* its reader thread polls every millisecond and ends silently when the port fails;
  :class:`Reader` blocks in ``read`` and says why it ended.

Only this module and the backend import pyfirmata2, and only once a firmata run starts.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import pyfirmata2  # type: ignore[import-untyped]
import serial

from subsume.backends.firmata import protocol as fp
from subsume.backends.firmata.protocol import PinCaps
from subsume.errors import BackendError

__all__ = ["BoardInfo", "Reader", "connect"]

#: How long one ``read`` waits for a byte, so that the reader notices it is asked to stop.
READ_TIMEOUT_S = 0.05


@dataclass
class BoardInfo:
    """What the board said about itself at start."""

    protocol: tuple[int, int] | None = None
    firmware: str | None = None
    firmware_version: tuple[int, int] | None = None
    caps: list[PinCaps] = field(default_factory=list)
    mapping: dict[int, int] | None = None

    @property
    def complete(self) -> bool:
        return (
            self.protocol is not None
            and self.firmware is not None
            and bool(self.caps)
            and self.mapping is not None
        )

    @property
    def pins(self) -> list[PinCaps]:
        """Every pin with its modes and analog channel."""
        return fp.with_channels(self.caps, self.mapping or {})

    def describe(self) -> str:
        fw, proto = self.firmware_version, self.protocol
        version = "" if fw is None else f" {fw[0]}.{fw[1]}"
        protocol = "" if proto is None else f", Firmata {proto[0]}.{proto[1]}"
        return f"{self.firmware}{version}{protocol}"


class _BufferedPort:
    """The serial port as pyfirmata2 reads it, a byte per ``read()``, served from whatever
    the port had: one system call for a whole burst instead of one a byte.

    The reader thread holds the interpreter lock while it parses; byte by byte, a burst of
    reports (a sample and a run of encoder edges) kept the event loop's thread waiting for
    the lock in steps of the 5 ms switch interval (p95 9 ms in bench_firmata_latency.py).
    """

    def __init__(self, sp: serial.Serial) -> None:
        self.sp = sp
        self._buf = b""
        self._at = 0

    def read(self, size: int = 1) -> bytes:
        if self._at >= len(self._buf):
            sp = self.sp
            self._buf = sp.read(max(1, sp.in_waiting))
            self._at = 0
        out = self._buf[self._at : self._at + size]
        self._at += len(out)
        return out

    def inWaiting(self) -> int:  # pyfirmata2 asks by this name
        return len(self._buf) - self._at + int(self.sp.in_waiting)

    def write(self, data: bytes) -> int | None:
        n: int | None = self.sp.write(data)
        return n

    def close(self) -> None:
        self.sp.close()

    @property
    def port(self) -> str | None:
        name: str | None = self.sp.port
        return name


class _Board(pyfirmata2.Board):  # type: ignore[misc]
    """pyfirmata2's Board without its constructor's wait and guesswork (see the module)."""

    def __init__(self, sp: serial.Serial, name: str) -> None:
        # Not Board.__init__: it sleeps 5 s and guesses the layout (see the module docstring).
        self.sp = _BufferedPort(sp)
        self.name = name
        self.samplerThread = None
        self._layout = None
        # Until setup_layout: reports that arrive meanwhile find no pin and are dropped.
        self.analog: list[Any] = []
        self.digital: list[Any] = []
        self.digital_ports: list[Any] = []
        self._command_handlers: dict[int, Any] = {}
        self.info = BoardInfo()
        self._set_default_handlers()
        self.add_cmd_handler(fp.CAPABILITY_RESPONSE, self._on_capabilities)
        self.add_cmd_handler(fp.ANALOG_MAPPING_RESPONSE, self._on_mapping)

    def __del__(self) -> None:
        pass  # the backend closes the port; the library's __del__ would touch a half-made board

    def _handle_report_version(self, major: int, minor: int) -> None:
        super()._handle_report_version(major, minor)
        self.info.protocol = (major, minor)

    def _handle_report_firmware(self, *data: int) -> None:
        if len(data) < 2:
            return
        super()._handle_report_firmware(*data)
        self.info.firmware = self.firmware
        self.info.firmware_version = self.firmware_version

    def _on_capabilities(self, *data: int) -> None:
        self.info.caps = fp.parse_capabilities(data)

    def _on_mapping(self, *data: int) -> None:
        self.info.mapping = fp.parse_analog_mapping(data)

    def layout(self) -> dict[str, tuple[int, ...]]:
        """The board as pyfirmata2's ``setup_layout`` takes it, from the replies."""
        pins = self.info.pins
        return {
            "digital": tuple(range(len(pins))),
            "analog": tuple(sorted(p.channel for p in pins if p.channel is not None)),
            "pwm": tuple(p.pin for p in pins if p.can("pwm")),
            "servo": tuple(p.pin for p in pins if p.can("servo")),
            "disabled": tuple(p.pin for p in pins if not p.modes),
        }


def connect(port: str, baud: int, timeout_s: float) -> tuple[Any, BoardInfo]:
    """Open ``port``, ask the board what it is and has, and return pyfirmata2's board set up
    for it (its pins, as the replies say) with what it said.

    Raises :class:`BackendError` when the port cannot be opened or the board does not answer
    as a Firmata board within ``timeout_s`` (an Uno resets when its port opens: StandardFirmata
    answers about 2 s later).
    """
    try:
        sp = serial.Serial(port, baud, timeout=READ_TIMEOUT_S)
    except (serial.SerialException, OSError, ValueError) as exc:
        raise BackendError(
            f"cannot open the Firmata board's port {port}: {exc}; is it plugged in and the"
            " path right?"
        ) from None
    board = _Board(sp, port)
    try:
        deadline = time.monotonic() + timeout_s
        asked = -1.0
        while not board.info.complete:
            now = time.monotonic()
            if now >= deadline:
                raise BackendError(_silent(port, board.info, timeout_s))
            if now - asked >= 0.5:  # asked again: a board that was resetting missed the first
                asked = now
                sp.write(bytes((fp.REPORT_VERSION,)))
                for command in (fp.REPORT_FIRMWARE, fp.CAPABILITY_QUERY, fp.ANALOG_MAPPING_QUERY):
                    board.send_sysex(command, [])
            _iterate_once(board)
        board.setup_layout(board.layout())
    except BaseException:
        sp.close()
        raise
    return board, board.info


def _silent(port: str, info: BoardInfo, timeout_s: float) -> str:
    missing = [
        what
        for what, got in (
            ("its protocol version", info.protocol),
            ("its firmware", info.firmware),
            ("its capabilities", info.caps or None),
            ("its analog mapping", info.mapping),
        )
        if got is None
    ]
    return (
        f"the board on {port} did not tell {', '.join(missing)} within {timeout_s:g} s; is"
        " StandardFirmata uploaded to it, at the baud rate given?"
    )


def _iterate_once(board: Any) -> None:
    """Read and dispatch one message, if a byte comes within the read timeout."""
    # TypeError: a message cut off by the read timeout (``ord(b"")``); the next byte starts over.
    with contextlib.suppress(TypeError):
        board.iterate()


class Reader(threading.Thread):
    """Reads the board's messages and dispatches them to pyfirmata2's handlers until told to
    stop or the port fails; then calls ``on_end`` with the reason (None: told to stop)."""

    def __init__(self, board: Any, on_end: Callable[[str | None], None]) -> None:
        super().__init__(name=f"firmata reader {board.name}", daemon=True)
        self.board = board
        self.on_end = on_end
        self._stopping = threading.Event()

    def stop(self) -> None:
        self._stopping.set()

    def run(self) -> None:
        reason: str | None = None
        try:
            while not self._stopping.is_set():
                _iterate_once(self.board)
        except (serial.SerialException, OSError) as exc:
            if not self._stopping.is_set():
                reason = _why(exc)
        except Exception as exc:  # a handler's bug must not pass silently either
            reason = f"{type(exc).__name__}: {exc}"
        self.on_end(reason)


def _why(exc: BaseException) -> str:
    """A port's failure in a few words: pyserial's texts for a vanished device are long."""
    text = str(exc)
    if "returned no data" in text or "Input/output error" in text or "Errno 5" in text:
        return "the port closed"
    return text or type(exc).__name__
