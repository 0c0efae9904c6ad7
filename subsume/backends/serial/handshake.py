"""The handshake on one opened port: HELLO request → manifest check → CONFIG → ACK → SENSORS.

A :class:`Connection` is one opened port, from open to ``connection_lost``; a reconnect makes
a new one. :func:`handshake` runs the steps on it and raises a one-sentence BackendError
naming the step that failed; a manifest that disagrees with the robot file is refused
before CONFIG, with one line per difference (:func:`check_device`).
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import Any, TypeAlias

from subsume.backends.serial.manifest import Manifest, ManifestAssembler, ManifestError, compare
from subsume.backends.serial.protocol import (
    TYPE_CONFIG,
    Ack,
    Config,
    HelloRequest,
    ManifestPart,
    Message,
)
from subsume.errors import BackendError

__all__ = ["Connection", "check_device", "handshake", "reconfigure"]

#: Resend a HELLO request this often until the manifest comes (the board may still boot).
HELLO_RETRY_S = 0.25
#: Resend CONFIG this often until its ACK comes.
CONFIG_RETRY_S = 0.25

#: What a device answers a HELLO request with: its manifest, or one that is not valid.
Reply: TypeAlias = Manifest | ManifestError


class Connection:
    """One opened port: its transport and what the handshake waits for on it."""

    __slots__ = ("ack", "acked", "assembler", "first", "hello", "lost", "transport")

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self.transport: asyncio.Transport | None = None
        self.hello: asyncio.Future[Reply] = loop.create_future()
        self.assembler = ManifestAssembler()
        self.ack: asyncio.Future[None] = loop.create_future()
        #: Set by the backend when the first acted-on SENSORS frame arrives.
        self.first: asyncio.Future[None] = loop.create_future()
        self.lost: asyncio.Future[str] = loop.create_future()
        #: True once CONFIG was acknowledged: SENSORS before that are ignored.
        self.acked = False

    def writable(self) -> bool:
        return self.transport is not None and not self.transport.is_closing()

    def take(self, msg: Message) -> None:
        """A handshake frame (MANIFEST part or ACK) from the device; others are ignored."""
        if isinstance(msg, ManifestPart):
            try:
                manifest = self.assembler.add(msg)
            except ManifestError as error:
                if not self.hello.done():
                    self.hello.set_result(error)
                return
            if manifest is not None and not self.hello.done():
                self.hello.set_result(manifest)
        elif isinstance(msg, Ack) and msg.acked_type == TYPE_CONFIG:
            self.acked = True
            if not self.ack.done():
                self.ack.set_result(None)

    def expect_ack(self) -> None:
        """The device reset (it forgets CONFIG): wait for a new ACK."""
        self.acked = False
        self.ack = asyncio.get_running_loop().create_future()

    def lost_reason(self) -> str | None:
        return self.lost.result() if self.lost.done() else None


def check_device(reply: Reply, expected: Manifest, *, port: str, robot: str) -> Manifest:
    """The device's manifest if it agrees with the robot file; else a BackendError.

    Every piece of device text in the message is escaped
    (:func:`~subsume.backends.serial.manifest.shown`): a name with a newline in it cannot
    add a line of its own.
    """
    if isinstance(reply, ManifestError):
        raise BackendError(f"{port} sent a manifest that is not valid: {reply}")
    differences = compare(expected, reply)
    if differences:
        lines = "\n".join(f"  {d}" for d in differences)
        raise BackendError(
            f"the device on {port} does not match robot '{robot}'; not driving it:\n{lines}"
        )
    return reply


async def handshake(
    conn: Connection,
    send: Callable[[Message], None],
    *,
    expected: Manifest,
    robot: str,
    port: str,
    config: Config,
    timeout_s: float,
    first_within_s: float,
) -> Manifest:
    """Run the handshake on ``conn``, writing with ``send``; the device's agreeing manifest."""
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout_s
    while not conn.hello.done():
        remaining = deadline - loop.time()
        if remaining <= 0:
            raise BackendError(
                f"no HELLO from {port} within {timeout_s:g} s: is the firmware flashed and"
                " the baud rate right?"
            )
        send(HelloRequest())
        await _wait(conn, conn.hello, min(HELLO_RETRY_S, remaining), port)
    manifest = check_device(conn.hello.result(), expected, port=port, robot=robot)

    deadline = loop.time() + timeout_s
    while not conn.ack.done():
        remaining = deadline - loop.time()
        if remaining <= 0:
            raise BackendError(f"{port} sent HELLO but did not acknowledge CONFIG")
        send(config)
        await _wait(conn, conn.ack, min(CONFIG_RETRY_S, remaining), port)

    # open() promises a first reading of every sensor: wait for the first SENSORS.
    await _wait(conn, conn.first, first_within_s, port)
    if not conn.first.done():
        raise BackendError(f"{port} acknowledged CONFIG but sends no SENSORS")
    return manifest


async def reconfigure(
    conn: Connection,
    send: Callable[[Message], None],
    config: Config,
    *,
    current: Callable[[], bool],
) -> None:
    """After a device reset (SENSORS without ``configured``): CONFIG again until an ACK, as
    long as ``current()`` says the backend still uses ``conn``."""
    while current() and not conn.acked and not conn.lost.done():
        send(config)
        await asyncio.wait((conn.ack, conn.lost), timeout=CONFIG_RETRY_S)


async def _wait(conn: Connection, fut: asyncio.Future[Any], timeout: float, port: str) -> None:
    """Wait for ``fut`` up to ``timeout``; raise BackendError if the port goes meanwhile."""
    await asyncio.wait((fut, conn.lost), timeout=timeout, return_when=asyncio.FIRST_COMPLETED)
    if conn.lost.done() and not fut.done():
        raise BackendError(f"lost {port} during the handshake: {conn.lost.result()}")
