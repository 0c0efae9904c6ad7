"""The pieces under :class:`~subsume.backends.serial.backend.SerialBackend` that know nothing of
link states: where each robot sensor sits in a SENSORS frame, opening the port with one clear
sentence per failure, and the asyncio protocol that hands bytes to the backend.

The emulated firmware uses :func:`channel_layout` too, so both ends agree on which firmware
channel feeds which robot sensor.
"""

from __future__ import annotations

import asyncio
import errno
import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal, Protocol, cast

from subsume.backends.serial.protocol import V1_LIGHT_CHANNELS, V1_RANGE_CHANNELS
from subsume.config.robot import RobotConfig
from subsume.errors import BackendError

__all__ = [
    "LinkProtocol",
    "SensorSlot",
    "channel_layout",
    "open_error_message",
    "open_port",
    "quiet_transport_errors",
]

log = logging.getLogger("subsume.serial")

SlotKind = Literal["light", "range", "encoder"]


@dataclass(frozen=True, slots=True)
class SensorSlot:
    """One robot sensor and the firmware channels ``first .. first + count - 1`` it reads."""

    name: str
    kind: SlotKind
    first: int
    count: int


def channel_layout(config: RobotConfig) -> list[SensorSlot]:
    """Map the robot's sensors to SENSORS channels, by kind, in the order the file declares them.

    Light sensors share the four light channels (A0..A3), rangefinders the two range channels
    (A4, A5), and one wheel encoder reads the encoder count. A robot that needs more channels
    than protocol v1 carries cannot run on the serial backend.
    """
    slots: list[SensorSlot] = []
    used = {"light": 0, "range": 0, "encoder": 0}
    limits = {"light": V1_LIGHT_CHANNELS, "range": V1_RANGE_CHANNELS, "encoder": 1}
    for name, cfg in config.sensors.items():
        group = cfg.v1_group
        if group not in limits:
            raise BackendError(
                f"sensor '{name}' (kind {cfg.kind}) cannot be read over serial protocol v1,"
                " which carries light, rangefinder and wheel encoder channels only"
            )
        kind = cast(SlotKind, group)
        count = cfg.elements()
        first = used[kind]
        if first + count > limits[kind]:
            raise BackendError(
                f"the robot file needs {first + count} {kind} channel(s) (sensor '{name}'),"
                f" but serial protocol v1 carries {limits[kind]}"
            )
        used[kind] = first + count
        slots.append(SensorSlot(name, kind, first, count))
    return slots


def open_error_message(port: str, exc: BaseException) -> str:
    """One sentence saying why ``port`` could not be opened and what to try."""
    code = getattr(exc, "errno", None)
    if code is None and isinstance(exc.__context__, OSError):
        code = exc.__context__.errno
    if code == errno.ENOENT:
        return f"serial port {port} does not exist: is the robot plugged in and the path right?"
    if code in (errno.EACCES, errno.EPERM):
        return (
            f"no permission to open serial port {port}: add your user to the group that owns"
            " it (often 'dialout') and log in again"
        )
    if code in (errno.EBUSY, errno.EAGAIN, errno.EWOULDBLOCK):
        return f"serial port {port} is busy: is another program using it?"
    if code in (errno.ENXIO, errno.ENODEV, errno.EIO):
        return f"serial port {port} is not answering (unplugged?)"
    text = str(exc).strip() or type(exc).__name__
    return f"cannot open serial port {port}: {text}"


class _Sink(Protocol):
    """What the protocol reports to (the backend), per connection."""

    def _on_data(self, conn: Any, data: bytes) -> None: ...
    def _on_lost(self, conn: Any, exc: Exception | None) -> None: ...


class LinkProtocol(asyncio.Protocol):
    """Forwards one connection's bytes and its end to the backend, tagged with the connection.

    The tag lets the backend ignore a late ``connection_lost`` from a port it already gave up.
    """

    __slots__ = ("_conn", "_sink")

    def __init__(self, sink: _Sink, conn: object) -> None:
        self._sink = sink
        self._conn = conn

    def data_received(self, data: bytes) -> None:
        self._sink._on_data(self._conn, data)

    def connection_lost(self, exc: Exception | None) -> None:
        self._sink._on_lost(self._conn, exc)


async def open_port(
    port: str, baud: int, protocol_factory: Callable[[], asyncio.Protocol]
) -> asyncio.Transport:
    """Open ``port`` with pyserial under pyserial-asyncio-fast; raise a one-line BackendError.

    ``exclusive`` takes an advisory lock, so a second host on the same robot fails clearly
    instead of both fighting over the motors.
    """
    import serial
    import serial_asyncio_fast

    loop = asyncio.get_running_loop()
    try:
        transport, _ = await serial_asyncio_fast.create_serial_connection(
            loop, protocol_factory, port, baudrate=baud, exclusive=True
        )
    except (serial.SerialException, OSError, ValueError) as exc:
        raise BackendError(open_error_message(port, exc)) from None
    result: asyncio.Transport = transport
    return result


def quiet_transport_errors(loop: asyncio.AbstractEventLoop) -> Callable[[], None]:
    """Keep the transport's own report of a failed write off the loop's exception handler.

    pyserial-asyncio-fast reports a write to a vanished port through the loop's exception
    handler (a logged traceback) and then calls ``connection_lost``, which the backend handles
    as an unplug. Returns a function that puts the previous handler back.
    """
    previous = loop.get_exception_handler()

    def handler(the_loop: asyncio.AbstractEventLoop, context: dict[str, Any]) -> None:
        if isinstance(context.get("protocol"), LinkProtocol):
            log.debug("serial transport: %s: %s", context.get("message"), context.get("exception"))
            return
        if previous is not None:
            previous(the_loop, context)
        else:
            the_loop.default_exception_handler(context)

    loop.set_exception_handler(handler)

    def restore() -> None:
        # Only when nobody installed another handler on top of ours since.
        if loop.get_exception_handler() is handler:
            loop.set_exception_handler(previous)

    return restore
