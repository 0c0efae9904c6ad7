"""The pieces under :class:`~subsume.backends.serial.backend.SerialBackend` that know nothing of
link states: opening the port with one clear sentence per failure, and the asyncio protocol
that hands bytes to the backend.
"""

from __future__ import annotations

import asyncio
import errno
import logging
from collections.abc import Callable
from typing import Any, Protocol

from subsume.errors import BackendError

__all__ = [
    "LinkProtocol",
    "open_error_message",
    "open_port",
    "quiet_transport_errors",
]

log = logging.getLogger("subsume.serial")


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
