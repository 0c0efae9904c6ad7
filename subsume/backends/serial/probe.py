"""Ask a device what it is without driving it: ``subsume check ROBOT --device PORT``.

The probe sends HELLO requests only (no CONFIG, no MOTOR), so the device's motors stay off,
and compares the manifest it answers with the one the robot file implies.
"""

from __future__ import annotations

import asyncio
from dataclasses import dataclass
from typing import Any

from subsume.backends.serial.link import LinkProtocol, open_port, quiet_transport_errors
from subsume.backends.serial.protocol import DEFAULT_BAUD, HelloRequest
from subsume.backends.serial.protocol import Hello as HelloV1
from subsume.backends.serial.protocol_v2 import (
    PROTOCOL_VERSION,
    FrameDecoder,
    Manifest,
    ManifestAssembler,
    ManifestError,
    ManifestPart,
    compare,
    encode_frame,
    manifest_for,
)
from subsume.config.robot import RobotConfig
from subsume.errors import BackendError

__all__ = ["ProbeResult", "probe"]

#: Resend the HELLO request this often until an answer comes.
RETRY_S = 0.25


@dataclass(frozen=True)
class ProbeResult:
    """What the device said (``lines``) and how it differs from the robot file."""

    lines: list[str]
    differences: list[str]
    manifest: Manifest | None


class _Listener:
    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self.decoder = FrameDecoder()
        self.assembler = ManifestAssembler()
        self.reply: asyncio.Future[Manifest | HelloV1 | ManifestError] = loop.create_future()
        self.lost: asyncio.Future[str] = loop.create_future()

    def _on_data(self, conn: Any, data: bytes) -> None:
        for frame in self.decoder.feed(data):
            msg = frame.message
            if self.reply.done():
                return
            if isinstance(msg, HelloV1):
                self.reply.set_result(msg)
            elif isinstance(msg, ManifestPart):
                try:
                    manifest = self.assembler.add(msg)
                except ManifestError as error:
                    self.reply.set_result(error)
                    continue
                if manifest is not None:
                    self.reply.set_result(manifest)

    def _on_lost(self, conn: Any, exc: Exception | None) -> None:
        if not self.lost.done():
            self.lost.set_result("port closed" if exc is None else str(exc))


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
        while not listener.reply.done():
            remaining = deadline - loop.time()
            if remaining <= 0 or listener.lost.done():
                raise BackendError(
                    f"no HELLO from {port} within {timeout_s:g} s: is the firmware flashed and"
                    " the baud rate right?"
                )
            transport.write(encode_frame(HelloRequest(), seq))
            seq = (seq + 1) & 0xFF
            await asyncio.wait(
                (listener.reply, listener.lost),
                timeout=min(RETRY_S, remaining),
                return_when=asyncio.FIRST_COMPLETED,
            )
    finally:
        transport.close()
        restore()
    reply = listener.reply.result()
    if isinstance(reply, HelloV1):
        text = (
            f"{port} speaks serial protocol v1 (firmware {reply.fw_major}.{reply.fw_minor},"
            f" no manifest), but this host speaks v{PROTOCOL_VERSION}"
        )
        return ProbeResult([f"device: {text}"], [text], None)
    if isinstance(reply, ManifestError):
        text = f"{port} sent a manifest that is not valid: {reply}"
        return ProbeResult([f"device: {text}"], [text], None)
    expected = manifest_for(config)
    differences = compare(expected, reply)
    lines = [f"device {port}: {line}" for line in reply.describe()]
    verdict = "agrees with" if not differences else f"differs in {len(differences)} way(s) from"
    lines.append(f"device {port}: manifest {verdict} robot '{config.robot}'")
    return ProbeResult(lines, differences, reply)
