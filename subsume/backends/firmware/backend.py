"""The firmware backend: the robot's compiled firmware on an emulated chip, in the simulated arena.

Three things share the loop's virtual clock, stepped inline (no threads, no pty):

* the pymunk :class:`~subsume.backends.sim.world.World`, one physics step at a time;
* the firmware on simavr's emulated microcontroller (:class:`~subsume.backends.firmware.avr.Avr`),
  run cycle by cycle up to each instant the loop reaches;
* the host's own serial link, :class:`~subsume.backends.serial.backend.SerialBackend` itself
  (HELLO, manifest check, CONFIG, MOTOR, SENSORS, stale and reconnect rules), whose transport
  is the emulated UART: bytes move at the simulated instant they are sent.

At each physics step boundary the wheels take the powers the firmware's motor-driver pins
command (PWM duty and direction), the world steps, and each sensor's raw reading goes onto
the pins its ``hardware:`` entry names (:mod:`subsume.backends.firmware.wiring`). The host
reads the UART every ``poll_ms`` (a USB adapter's latency), so a run is deterministic for a
seed: the same seed gives the same trace.
"""

from __future__ import annotations

import asyncio
import hashlib
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any, ClassVar

from subsume.backends.base import BackendEvent, SteppedBackend
from subsume.backends.firmware.avr import Avr, elf_problem
from subsume.backends.firmware.settings import BoardSettings
from subsume.backends.firmware.wiring import SensorDriver, Wiring
from subsume.backends.serial.backend import SerialBackend
from subsume.backends.serial.settings import LinkSettings
from subsume.backends.sim.world import World
from subsume.core.signals import SignalBus
from subsume.errors import BackendError, UsageError
from subsume.missions.base import Mission
from subsume.schema.arena import ArenaConfig
from subsume.schema.board import UNO
from subsume.schema.robot import RobotConfig

__all__ = ["FirmwareBackend", "default_elf"]

#: The source checkout this package runs from: where ``make -C firmware`` leaves its builds.
_CHECKOUT = Path(__file__).resolve().parents[3]


def default_elf(robot: RobotConfig) -> Path:
    """What ``make -C firmware`` builds for ``robot`` in this checkout:
    ``firmware/ROBOT/build-uno/ROBOT.elf`` (arduino-mk's folder for the file's board)."""
    name = robot.robot
    board = robot.hardware.board_spec if robot.hardware is not None else UNO
    build = f"build-{board.board_tag}" + (f"-{board.board_sub}" if board.board_sub else "")
    return _CHECKOUT / "firmware" / name / build / f"{name}.elf"


class _UartTransport(asyncio.Transport):
    """The host's end of the emulated board's UART: writes go to its receive FIFO."""

    def __init__(self, board: FirmwareBackend, protocol: asyncio.Protocol) -> None:
        super().__init__()
        self._board = board
        self._protocol = protocol
        self._closing = False

    def write(self, data: bytes | bytearray | memoryview) -> None:
        if not self._closing:
            self._board._to_firmware(bytes(data))

    def is_closing(self) -> bool:
        return self._closing

    def close(self) -> None:
        if self._closing:
            return
        self._closing = True
        self._board._detach(self)
        asyncio.get_running_loop().call_soon(self._protocol.connection_lost, None)

    def abort(self) -> None:
        self.close()

    def get_protocol(self) -> asyncio.BaseProtocol:
        return self._protocol


class _Link(SerialBackend):
    """The serial backend, unchanged but for its port: the emulated board's UART."""

    def __init__(self, board: FirmwareBackend, config: RobotConfig, settings: LinkSettings) -> None:
        super().__init__(config, f"simavr:{board.elf.name}", settings=settings)
        self._board = board

    async def _open_transport(
        self, protocol_factory: Callable[[], asyncio.Protocol]
    ) -> asyncio.Transport:
        return self._board._attach(protocol_factory())


class FirmwareBackend(SteppedBackend):
    """A robot's firmware (an ``.elf``) on an emulated board in a simulated arena."""

    kind: ClassVar[str] = "firmware"
    virtual_time: ClassVar[bool] = True

    def __init__(
        self,
        config: RobotConfig,
        arena: ArenaConfig,
        elf: Path,
        *,
        settings: BoardSettings | None = None,
        seed: int = 0,
    ) -> None:
        super().__init__()
        settings = settings or BoardSettings()
        self.config = config
        self.arena = arena
        self.elf = Path(elf)
        self.settings = settings
        self.seed = seed
        if self.elf.is_dir():
            raise UsageError(f"firmware {self.elf} is a folder: name the .elf file inside it")
        if not self.elf.is_file():
            raise BackendError(
                f"firmware {self.elf} does not exist: build it with `make -C firmware`, or name"
                " another with --elf"
            )
        #: The firmware image's digest, for the trace header (whatif checks it).
        image = self.elf.read_bytes()
        if (problem := elf_problem(image)) is not None:
            raise UsageError(f"firmware {self.elf} is {problem}: name the robot's .elf with --elf")
        self.elf_sha256 = hashlib.sha256(image).hexdigest()
        self.wiring = Wiring.of(config)
        self.physics_dt_s = settings.physics_dt_s
        self.poll_s = settings.poll_ms / 1000.0
        self.link = _Link(
            self,
            config,
            LinkSettings(
                report_period_ms=settings.report_period_ms,
                motor_timeout_ms=settings.motor_timeout_ms,
            ),
        )
        #: The arena file's path, for the trace header (None when built from a model).
        self.arena_file: str | None = None
        self.world: World | None = None
        self.avr: Avr | None = None
        self._protocol: asyncio.Protocol | None = None
        self._transport: _UartTransport | None = None
        self._open = False
        self._t0 = 0.0
        self._next = math.inf
        self._steps = 0
        self._cycles_per_s = float(self.wiring.board.f_cpu_hz)
        self._step_cycles = round(self.physics_dt_s * self._cycles_per_s)
        #: The sensors put on their pins at their own rate (period, and how many so far).
        self._due: list[tuple[SensorDriver, float]] = []
        self._sensor_count: list[int] = []
        #: The counters, given their edges every physics step.
        self._counters: list[SensorDriver] = []
        self._events: list[BackendEvent] = []
        self._crash_noted = False
        self._snapshot: dict[str, Any] | None = None

    # Backend interface ---------------------------------------------------------------------

    def attach(self, bus: SignalBus) -> None:
        super().attach(bus)
        self.link.attach(bus)

    def _build_world(self) -> World:
        return World(
            self.arena,
            self.config.body,
            self.config.sensors,
            seed=self.seed,
            physics_dt_s=self.physics_dt_s,
        )

    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        self.world = self._build_world()
        self._snapshot = self.world.snapshot()
        board = self.wiring.board
        self.avr = avr = Avr(self.elf, mcu=board.mcu, frequency_hz=board.f_cpu_hz)
        self._t0 = loop.time()
        self._steps = 0
        self._counters = [d for d in self.wiring.sensors if d.board_input == "counter"]
        self._due = []
        for d in self.wiring.sensors:
            d.last = None
            d.start(avr)
            if d.board_input != "counter":
                period = 1.0 / self.config.sensors[d.name].rate_hz
                self._due.append((d, period))
        self._sensor_count = [0] * len(self._due)
        self._open = True
        self._next = self._t0
        try:
            await self.link.open()
        except BaseException:
            self._shut()
            raise

    def next_event_time(self) -> float:
        return self._next if self._open else math.inf

    def advance_to(self, t: float) -> None:
        avr, world = self.avr, self.world
        if not self._open or avr is None or world is None:
            return
        rel = t - self._t0
        dt = self.physics_dt_s
        per_s = self._cycles_per_s
        while self._steps * dt <= rel + 1e-9:
            self._boundary(avr, world)
        data = avr.advance(round(rel * per_s))
        if data and self._protocol is not None:
            self._protocol.data_received(data)
        if not avr.running and not self._crash_noted:
            self._crash_noted = True
            what = "crashed" if avr.crashed else "stopped"
            self._events.append(BackendEvent(t, "firmware_stopped", {"state": what}))
        # The next poll of the UART, on a fixed grid so that the schedule never depends on
        # which timers happened to wake the loop.
        poll = self.poll_s
        self._next = self._t0 + (math.floor(rel / poll + 1e-6) + 1) * poll

    def _boundary(self, avr: Avr, world: World) -> None:
        """One physics step: the wheels from the motor pins, the readings onto the pins.

        Run at the step's start instant ``k * dt``: the world first completes the step before
        (with the powers taken at its start), so it never runs ahead of the loop's clock.
        """
        k = self._steps
        dt = self.physics_dt_s
        b = k * dt
        avr.run_until(round(b * self._cycles_per_s))
        if k > 0:
            world.step()
        peek = avr.peek
        world.set_wheels(self.wiring.left.power(peek), self.wiring.right.power(peek))
        read = world.read_raw
        # The wheel's ticks of the step just done, spread over the step to come: the encoder
        # lags the body by one physics step (10 ms by default).
        for d in self._counters:
            d.apply(avr, read(d.name), self._step_cycles)
        counts = self._sensor_count
        for i, (d, period) in enumerate(self._due):
            if counts[i] * period <= b + 1e-9:
                d.apply(avr, read(d.name), self._step_cycles)
                counts[i] += 1
        self._steps = k + 1

    def set_motors(self, left: float, right: float) -> None:
        self.last_motors = (left, right)
        self.link.set_motors(left, right)

    def stop_motors(self) -> None:
        self.last_motors = (0.0, 0.0)
        self.link.stop_motors()

    async def close(self) -> None:
        self.last_motors = (0.0, 0.0)
        try:
            await self.link.close()
        finally:
            self._shut()

    def _shut(self) -> None:
        self._open = False
        if self.world is not None:
            self.world.set_wheels(0.0, 0.0)
        avr, self.avr = self.avr, None
        if avr is not None:
            avr.close()

    # The emulated UART -----------------------------------------------------------------------

    def _attach(self, protocol: asyncio.Protocol) -> asyncio.Transport:
        if self.avr is None:
            raise BackendError("the emulated board is not running")
        transport = _UartTransport(self, protocol)
        self._transport, self._protocol = transport, protocol
        protocol.connection_made(transport)
        return transport

    def _detach(self, transport: _UartTransport) -> None:
        if self._transport is transport:
            self._transport = self._protocol = None

    def _to_firmware(self, data: bytes) -> None:
        if self.avr is not None:
            self.avr.uart_push(data)

    # What the run reports ----------------------------------------------------------------------

    def mission(self) -> Mission | None:
        return self.arena.mission.create(self.arena, self.config)

    def drain_events(self) -> list[BackendEvent]:
        out = self.link.drain_events()
        if self._events:
            out += self._events
            self._events = []
        world = self.world
        if world is not None and world.has_events:
            t0 = self._t0
            out += [BackendEvent(t0 + e.time_s, e.kind, e.data) for e in world.drain_events()]
        return out

    def pose(self) -> tuple[float, float, float] | None:
        return self.world.pose if self.world is not None else None

    def summary(self) -> dict[str, Any]:
        out: dict[str, Any] = dict(self.link.summary())
        if self.world is not None:
            out["distance_m"] = round(self.world.travel_m, 4)
            out["arena"] = self.arena.name
        return out

    def header(self) -> dict[str, Any]:
        snapshot = self._snapshot or self._build_world().snapshot()
        link = self.link.header()
        return {
            "type": self.kind,
            "elf": str(self.elf),
            "elf_sha256": self.elf_sha256,
            "board": self.wiring.board.name,
            "physics_dt_s": self.physics_dt_s,
            "poll_ms": self.settings.poll_ms,
            "arena": snapshot,
            **{
                k: link[k]
                for k in (
                    "protocol",
                    "report_period_ms",
                    "motor_timeout_ms",
                    "firmware",
                    "manifest_hash",
                )
            },
        }
