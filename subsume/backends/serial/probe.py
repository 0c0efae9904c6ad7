"""Ask a device what it is without driving it: ``subsume check ROBOT --device PORT``.

The probe sends HELLO requests only (no CONFIG, no MOTOR), so the device's motors stay off,
and compares the manifest it answers with the one the robot file implies.
"""

from __future__ import annotations

import asyncio
from dataclasses import dataclass
from typing import Any

from subsume.backends.serial.handshake import HELLO_RETRY_S, Connection
from subsume.backends.serial.link import LinkProtocol, open_port, quiet_transport_errors
from subsume.backends.serial.manifest import Manifest, ManifestError, compare, manifest_for
from subsume.backends.serial.protocol import DEFAULT_BAUD, FrameDecoder, HelloRequest, encode_frame
from subsume.errors import BackendError
from subsume.schema.robot import RobotConfig

__all__ = ["ProbeResult", "probe"]


@dataclass(frozen=True)
class ProbeResult:
    """What the device said (``lines``) and how it differs from the robot file."""

    lines: list[str]
    differences: list[str]
    manifest: Manifest | None


class _Listener:
    """Hands the device's frames to a :class:`Connection`, which assembles the manifest."""

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self.decoder = FrameDecoder()
        self.conn = Connection(loop)

    def _on_data(self, conn: Any, data: bytes) -> None:
        for frame in self.decoder.feed(data):
            self.conn.take(frame.message)

    def _on_lost(self, conn: Any, exc: Exception | None) -> None:
        if not self.conn.lost.done():
            self.conn.lost.set_result("port closed" if exc is None else str(exc))


async def probe(
    config: RobotConfig, port: str, *, baud: int | None = None, timeout_s: float = 2.0
) -> ProbeResult:
    """Read the device's manifest on ``port`` and compare it with ``config``'s."""
    loop = asyncio.get_running_loop()
    listener = _Listener(loop)
    restore = quiet_transport_errors(loop)
    transport = await open_port(port, baud or DEFAULT_BAUD, lambda: LinkProtocol(listener, None))
    try:
        deadline = loop.time() + timeout_s
        seq = 0
        while not listener.conn.hello.done():
            remaining = deadline - loop.time()
            if remaining <= 0 or listener.conn.lost.done():
                raise BackendError(
                    f"no HELLO from {port} within {timeout_s:g} s: is the firmware flashed and"
                    " the baud rate right?"
                )
            transport.write(encode_frame(HelloRequest(), seq))
            seq = (seq + 1) & 0xFF
            await asyncio.wait(
                (listener.conn.hello, listener.conn.lost),
                timeout=min(HELLO_RETRY_S, remaining),
                return_when=asyncio.FIRST_COMPLETED,
            )
    finally:
        transport.close()
        restore()
    reply = listener.conn.hello.result()
    if isinstance(reply, ManifestError):
        text = f"{port} sent a manifest that is not valid: {reply}"
        return ProbeResult([f"device: {text}"], [text], None)
    expected = manifest_for(config)
    differences = compare(expected, reply)
    lines = [f"device {port}: {line}" for line in reply.describe()]
    verdict = "agrees with" if not differences else f"differs in {len(differences)} way(s) from"
    lines.append(f"device {port}: manifest {verdict} robot '{config.robot}'")
    return ProbeResult(lines, differences, reply)
