"""The emulated robot4 firmware, driven by a bare protocol v2 host over a real pty.

The host here is a few lines on top of pyserial-asyncio-fast, not the serial backend, so these
tests pin down what the emulator does on the wire (the firmware's behaviour and timing)
independently of how the backend reacts to it.
"""

from __future__ import annotations

import asyncio
import itertools
import os
import signal
import statistics
import subprocess
import sys
from collections.abc import Callable, Iterator
from typing import Any

import pytest
from conftest import REPO

from subsume.backends.serial.emulator import Emulator, duty_power
from subsume.backends.serial.manifest import ManifestAssembler, ReadingsLayout, manifest_for
from subsume.backends.serial.protocol import (
    TYPE_CONFIG,
    Ack,
    Config,
    Frame,
    FrameDecoder,
    HelloRequest,
    ManifestPart,
    Message,
    Motor,
    Sensors,
    encode_frame,
)
from subsume.core.files import load_arena, load_robot

serial_asyncio_fast = pytest.importorskip("serial_asyncio_fast")

ROBOT4 = load_robot(REPO / "robots" / "robot4.yaml")
ARENA = load_arena(REPO / "sims" / "arena.yaml")
WAIT_S = 3.0
MANIFEST = manifest_for(ROBOT4)
LAYOUT = ReadingsLayout(MANIFEST.sensors)


def raw(reading: Sensors) -> dict[str, tuple[int, ...]]:
    """A SENSORS frame's raw values, by sensor name, as robot4's manifest lays them out."""
    values = LAYOUT.unpack(reading.readings)
    return {ch.name: v for ch, v in zip(MANIFEST.sensors, values, strict=True)}


def is_hello(msg: Message) -> bool:
    """The last MANIFEST part: the answer to HELLO is complete."""
    return isinstance(msg, ManifestPart) and msg.index == msg.total - 1


@pytest.fixture
def make_emulator() -> Iterator[Callable[..., Emulator]]:
    started: list[Emulator] = []

    def make(**kwargs: Any) -> Emulator:
        emu = Emulator(ROBOT4, ARENA, **kwargs).start()
        started.append(emu)
        return emu

    yield make
    for emu in started:
        emu.stop()
        assert emu.error is None, f"the emulator thread failed: {emu.error!r}"


class RawHost(asyncio.Protocol):
    """A minimal host: sends frames, keeps every good frame received with its arrival time."""

    def __init__(self) -> None:
        loop = asyncio.get_running_loop()
        self.loop = loop
        self.decoder = FrameDecoder()
        self.frames: list[tuple[float, Frame]] = []
        self.lost: asyncio.Future[Exception | None] = loop.create_future()
        self.transport: asyncio.Transport | None = None
        self._arrived = asyncio.Event()
        self._seq = 0

    @classmethod
    async def connect(cls, port: str) -> RawHost:
        host = cls()
        transport, _ = await serial_asyncio_fast.create_serial_connection(
            host.loop, lambda: host, port, baudrate=115200
        )
        host.transport = transport
        return host

    def data_received(self, data: bytes) -> None:
        now = self.loop.time()
        for frame in self.decoder.feed(data):
            self.frames.append((now, frame))
        self._arrived.set()

    def connection_lost(self, exc: Exception | None) -> None:
        if not self.lost.done():
            self.lost.set_result(exc)

    def send(self, msg: Message) -> None:
        assert self.transport is not None
        self.transport.write(encode_frame(msg, self._seq))
        self._seq += 1

    async def wait_for(
        self, wanted: Callable[[Message], bool], *, after: int = 0, timeout: float = WAIT_S
    ) -> tuple[int, float, Message]:
        """The first frame at index >= ``after`` whose message is ``wanted``."""

        async def scan() -> tuple[int, float, Message]:
            i = after
            while True:
                while i < len(self.frames):
                    t, frame = self.frames[i]
                    if wanted(frame.message):
                        return i, t, frame.message
                    i += 1
                self._arrived.clear()
                await self._arrived.wait()

        return await asyncio.wait_for(scan(), timeout)

    async def whole_manifest(self) -> list[ManifestPart]:
        """The parts of the first manifest received whole.

        The boot manifest may arrive cut: pyserial flushes the port's input as it opens it,
        which can fall between the emulator's writes of two parts, leaving only the tail.
        """
        after = 0
        while True:
            i, _, _ = await self.wait_for(is_hello, after=after)
            parts: list[ManifestPart] = []
            for _, frame in reversed(self.frames[: i + 1]):
                msg = frame.message
                if not isinstance(msg, ManifestPart) or msg.index != msg.total - 1 - len(parts):
                    break
                parts.insert(0, msg)
                if msg.index == 0:
                    return parts
            after = i + 1

    def sensors(self, after: int = 0) -> list[Sensors]:
        return [f.message for _, f in self.frames[after:] if isinstance(f.message, Sensors)]

    async def handshake(self, config: Config) -> int:
        """HELLO then CONFIG; returns the index of the ACK."""
        self.send(HelloRequest())
        await self.wait_for(is_hello)
        self.send(config)
        i, _, _ = await self.wait_for(lambda m: isinstance(m, Ack))
        return i

    async def close(self) -> None:
        if self.transport is not None and not self.transport.is_closing():
            self.transport.close()
        await asyncio.wait_for(asyncio.shield(self.lost), WAIT_S)


@pytest.mark.asyncio
async def test_hello_config_ack_then_sensors_at_the_configured_period(
    make_emulator: Callable[..., Emulator],
) -> None:
    emu = make_emulator()
    host = await RawHost.connect(emu.port)
    try:
        host.send(HelloRequest())
        # The manifest, in order and whole, is robot4's robot file's.
        assembler = ManifestAssembler()
        parts = await host.whole_manifest()
        assert len(parts) >= 2  # robot4's manifest spans two frames
        assert [assembler.add(p) for p in parts][-1] == MANIFEST
        host.send(Config(report_period_ms=10, motor_timeout_ms=300))
        ack_at, _, ack = await host.wait_for(lambda m: isinstance(m, Ack))
        assert ack == Ack(TYPE_CONFIG)
        await host.wait_for(lambda m: isinstance(m, Sensors), after=ack_at + 12)
        reports = host.sensors(ack_at)
        assert all(r.configured for r in reports)
        steps = [b.device_time_ms - a.device_time_ms for a, b in itertools.pairwise(reports)]
        # The firmware keeps its cadence, never faster than the period: a late tick makes
        # one step longer and, catching up, the next one shorter; a long stall restarts it.
        # (No upper bound: on a busy machine the emulator's thread wakes late, by any amount.)
        assert statistics.median(steps) >= 9
        assert emu.report_period_ms == 10 and emu.motor_timeout_ms == 300
        # Real raw readings: light counts and range counts within the 10-bit ADC range.
        assert all(0 <= v <= 1023 for r in reports for v in (*raw(r)["light"], *raw(r)["range"]))
        assert host.decoder.errors == 0 and host.decoder.seq_gaps == 0
    finally:
        await host.close()


@pytest.mark.asyncio
async def test_motor_frames_drive_the_world_with_pwm_quantisation(
    make_emulator: Callable[..., Emulator],
) -> None:
    emu = make_emulator()
    host = await RawHost.connect(emu.port)
    try:
        ack_at = await host.handshake(Config(20, 250))
        x0, y0, _ = emu.pose
        for _ in range(25):
            host.send(Motor(800, 800))
            await asyncio.sleep(0.02)
        _, _, moving = await host.wait_for(
            lambda m: isinstance(m, Sensors) and m.motor_active, after=ack_at
        )
        assert isinstance(moving, Sensors) and not moving.motors_stopped_by_timeout
        assert emu.motor == (800, 800)
        assert emu.motors()[-1][1:] == (0.8, 0.8)
        x1, y1, _ = emu.pose
        assert ((x1 - x0) ** 2 + (y1 - y0) ** 2) ** 0.5 > 0.05
        assert raw(host.sensors()[-1])["encoder"][0] > 0
    finally:
        await host.close()
    assert duty_power(1000) == 1.0 and duty_power(-5000) == -1.0 and duty_power(1) == 0.0
    assert duty_power(500) == pytest.approx(128 / 255)


@pytest.mark.asyncio
async def test_the_motor_timeout_stops_the_wheels_when_the_host_goes_silent(
    make_emulator: Callable[..., Emulator],
) -> None:
    emu = make_emulator()
    host = await RawHost.connect(emu.port)
    try:
        ack_at = await host.handshake(Config(report_period_ms=10, motor_timeout_ms=250))
        host.send(Motor(600, 600))
        await host.wait_for(lambda m: isinstance(m, Sensors) and m.motor_active, after=ack_at)
        motor_ms = emu.last_motor_ms
        # Then the host says nothing more.
        _, _, stopped = await host.wait_for(
            lambda m: isinstance(m, Sensors) and m.motors_stopped_by_timeout, after=ack_at
        )
        assert isinstance(stopped, Sensors)
        assert not stopped.motor_active
        waited = stopped.device_time_ms - motor_ms
        # Never early; late only by the next report plus however late this busy machine ran
        # the emulator's thread (a real board's loop() runs every few microseconds).
        assert 250 <= waited <= 250 + 10 + 100
        assert emu.motor == (0, 0) and emu.counters["motor_timeouts"] == 1
        # A valid MOTOR frame clears the flag again.
        host.send(Motor(0, 300))
        await host.wait_for(
            lambda m: isinstance(m, Sensors) and not m.motors_stopped_by_timeout and m.motor_active,
            after=ack_at,
        )
    finally:
        await host.close()


@pytest.mark.asyncio
async def test_corrupted_and_dropped_frames_are_counted_by_the_receiver(
    make_emulator: Callable[..., Emulator],
) -> None:
    emu = make_emulator(corrupt_rate=0.3, drop_rate=0.1, seed=5)
    host = await RawHost.connect(emu.port)
    try:
        # With 40 % of frames lost, a handshake takes retries, as a real host's would.
        for _ in range(40):
            host.send(HelloRequest())
            host.send(Config(5, 250))
            await asyncio.sleep(0.02)
            if any(isinstance(f.message, Ack) for _, f in host.frames):
                break
        await host.wait_for(lambda m: isinstance(m, Sensors), after=len(host.frames) + 40)
    finally:
        await host.close()
    decoder = host.decoder
    assert decoder.frames_ok > 40
    assert decoder.errors > 0 and decoder.resyncs > 0
    assert decoder.seq_gaps >= emu.counters["frames_dropped"] > 0
    assert emu.counters["frames_corrupted"] > 0
    assert emu.decoder.errors == 0  # the host's frames arrive intact


@pytest.mark.asyncio
async def test_a_frozen_board_goes_quiet_but_the_port_stays(
    make_emulator: Callable[..., Emulator],
) -> None:
    emu = make_emulator(freeze_after=0.3)
    host = await RawHost.connect(emu.port)
    try:
        await host.handshake(Config(20, 250))
        await asyncio.wait_for(asyncio.to_thread(emu.frozen.wait), WAIT_S)
        await asyncio.sleep(0.05)  # frames already on the way when it froze
        count = len(host.frames)
        host.send(HelloRequest())
        host.send(Motor(0, 0))
        await asyncio.sleep(0.2)
        assert len(host.frames) == count  # no SENSORS, no answer to HELLO
        assert emu.motors()[-1][1:] == (0.0, 0.0)  # but what it receives is recorded
        assert not host.lost.done() and os.path.exists(emu.port)
    finally:
        await host.close()


@pytest.mark.asyncio
async def test_unplugging_makes_the_port_vanish(make_emulator: Callable[..., Emulator]) -> None:
    emu = make_emulator()
    port = emu.port
    host = await RawHost.connect(port)
    await host.handshake(Config(20, 250))
    # Unplugged soon after the handshake, not at a fixed time after the start: on a busy
    # machine the handshake alone can take longer than that.
    emu.unplug_after = emu.millis() / 1000.0 + 0.05
    exc = await asyncio.wait_for(asyncio.shield(host.lost), WAIT_S)
    assert exc is not None  # the host sees the port fail, not a clean close
    # The board closes the pty before it flags the unplug: the host may see the loss first.
    await asyncio.wait_for(asyncio.to_thread(emu.unplugged.wait), WAIT_S)
    assert not os.path.exists(port)


@pytest.mark.asyncio
async def test_a_reset_forgets_the_config_and_says_hello(
    make_emulator: Callable[..., Emulator],
) -> None:
    emu = make_emulator()
    host = await RawHost.connect(emu.port)
    try:
        ack_at = await host.handshake(Config(10, 250))
        await host.wait_for(lambda m: isinstance(m, Sensors) and m.configured, after=ack_at)
        emu.reset()
        i, _, _ = await host.wait_for(is_hello, after=ack_at)
        _, _, report = await host.wait_for(lambda m: isinstance(m, Sensors), after=i)
        assert isinstance(report, Sensors) and not report.configured
        # The boot manifest's parts are the first frames after the reset: seq restarts at 0.
        first = host.frames[i][1]
        assert isinstance(first.message, ManifestPart)
        assert first.seq == first.message.index == first.message.total - 1
    finally:
        await host.close()


def test_subsume_emulate_prints_the_port_first_and_stops_on_sigterm() -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "subsume.cli", "emulate", "--seed", "2"],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        first = proc.stdout.readline()
        assert first.startswith("port: /dev/pts/"), first
        port = first.split(":", 1)[1].strip()

        async def talk() -> None:
            host = await RawHost.connect(port)
            try:
                await host.handshake(Config(20, 250))
            finally:
                await host.close()

        asyncio.run(talk())
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    assert "emulator stopped" in err and "lamps reached" in err
    assert "Traceback" not in err
