"""The firmata backend: a robot on a board running the stock StandardFirmata, in real time.

At open, the host asks the board for its protocol version, firmware, capabilities and analog
mapping (:func:`~subsume.backends.firmata.client.connect`) and refuses, one located line per
pin and exit 2, a robot file whose ``hardware:`` section needs a pin mode the board lacks. It
then sets every pin's mode, turns off the analog reports it does not read, sets the sampling
interval (:meth:`FirmataBackendConfig.sampling_ms`) and waits for a first whole sample.

* **Analogue sensors**: StandardFirmata sends each reported channel, in channel order, every
  sampling interval; the highest channel read closes a sample, and each sensor is published
  at its own rate from the samples (due within half a sampling interval means now).
* **Switches** and **encoders**: digital port reports, sent by the board on every change.
  StandardFirmata has no counter, so an encoder's rising edges are counted here from those
  reports (the direction pin LOW counts down); ``docs/hardware.md`` says what rate that holds.
* **Motors**: :meth:`set_motors` writes a PWM duty and the direction outputs at once, only
  what changed. StandardFirmata has no motor timeout: the host stops the motors on every way
  out (:meth:`stop_motors`, :meth:`close`).
* **Loss**: the port failing (a pulled cable, a closed pty) or no analog report for
  ``stale_after_s`` marks the link down (the ``link`` signal, a ``link_down`` event); the next
  control iteration ends the run with that reason. There is no reconnect: an Uno resets when
  its port opens, and would come back with its pins in their boot modes.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

from subsume.backends.base import Backend, BackendEvent
from subsume.backends.firmata.pins import MotorPlan, Wiring, mode_problems
from subsume.core.signals import Signal, SignalBus
from subsume.errors import BackendError, ConfigError

if TYPE_CHECKING:
    from subsume.backends.firmata.config import FirmataBackendConfig
    from subsume.backends.firmata.protocol import PinCaps
    from subsume.schema.robot import RobotConfig
    from subsume.schema.sensor import Converter

__all__ = ["FirmataBackend", "query_board"]

log = logging.getLogger("subsume.firmata")

#: How long close() waits for the reader thread to end.
CLOSE_WAIT_S = 1.0


@dataclass(slots=True)
class _Sensor:
    """One robot sensor as the board feeds it."""

    name: str
    board_input: str
    signal: Signal[Any]
    period_s: float
    convert: Converter
    #: Analog channels (analog), or Firmata pin numbers (digital, counter).
    sources: tuple[int, ...]
    direction: tuple[int, ...] | None
    due: float = -math.inf


class FirmataBackend(Backend):
    """A robot on a StandardFirmata board, through pyfirmata2.

    ``instrument=True`` records, for each sample acted on, the nanoseconds from the arrival of
    the analog report that closed it (in the reader thread) to the next motor write
    (:attr:`latencies_ns`).
    """

    kind: ClassVar[str] = "firmata"
    virtual_time: ClassVar[bool] = False

    def __init__(
        self,
        config: RobotConfig,
        port: str,
        *,
        baud: int,
        settings: FirmataBackendConfig,
        robot_file: Path | None = None,
        instrument: bool = False,
    ) -> None:
        super().__init__()
        self.config = config
        self.port = port
        self.baud = baud
        self.settings = settings
        self.robot_file = robot_file
        self.wiring = Wiring.of(config)
        self.sampling_ms = settings.sampling_ms(config)
        self.instrument = instrument
        self.latencies_ns: list[int] = []
        self.board: Any = None
        self.info: Any = None
        self.state = "idle"
        #: Why the link went down (None: it did not).
        self.lost_reason: str | None = None
        self.samples = 0
        self.edges = 0
        self._first_sample_at = 0.0
        self._last_sample_at = 0.0
        self._sensors: list[_Sensor] = []
        self._link: Signal[str] | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._reader: Any = None
        self._watch: asyncio.Task[None] | None = None
        self._events: list[BackendEvent] = []
        self._first = threading.Event()
        # Written by the reader thread, read on the loop's: ints and bools, one writer each.
        self._analog: dict[int, int] = {}
        self._levels: dict[int, bool] = {}
        self._counts: dict[int, int] = {}
        self._closing_channel = -1
        self._arrival_ns = 0
        self._written: dict[int, tuple[int, tuple[bool, ...]]] = {}
        self._last_stamp = -math.inf

    # Backend interface ---------------------------------------------------------------------

    def attach(self, bus: SignalBus) -> None:
        super().attach(bus)
        self._sensors = []
        for plan in self.wiring.sensors:
            cfg = self.config.sensors[plan.name]
            self._sensors.append(
                _Sensor(
                    plan.name,
                    plan.board_input,
                    bus[plan.name],
                    1.0 / cfg.rate_hz,
                    cfg.converter(self.config.body),
                    plan.pins,
                    plan.direction_pins,
                )
            )
        self._link = bus["link"] if "link" in bus else bus.add(Signal("link", "down"))

    async def open(self) -> None:
        if self.state not in ("idle", "closed"):
            raise BackendError(f"the firmata backend on {self.port} is already open")
        loop = asyncio.get_running_loop()
        self._loop = loop
        self.state = "starting"
        self.samples = 0
        self._first.clear()
        try:
            await loop.run_in_executor(None, self._start)
            # The first whole sample publishes every sensor once, before the run's clock starts.
            timeout = max(1.0, 20 * self.sampling_ms / 1000.0)
            if not await loop.run_in_executor(None, self._first.wait, timeout):
                raise BackendError(
                    f"the board on {self.port} sent no analog reading within {timeout:g} s of"
                    " being asked; is it running StandardFirmata?"
                )
            if self.lost_reason is not None:
                raise BackendError(
                    f"the board on {self.port} went away at start ({self.lost_reason})"
                )
        except BaseException:
            self.state = "closed"
            await loop.run_in_executor(None, self._shut)
            raise
        self.state = "up"
        self._publish_link("up")
        self._event("link_up", firmware=self.info.describe(), sampling_interval_ms=self.sampling_ms)
        self._publish(time.perf_counter_ns(), initial=True)
        self._watch = loop.create_task(self._watch_link(), name="firmata watch")

    def set_motors(self, left: float, right: float) -> None:
        self.last_motors = (left, right)
        if self.state != "up":
            if self.lost_reason is not None:
                raise BackendError(self._gone_message())
            return
        try:
            wrote = self._write(self.wiring.left, left) | self._write(self.wiring.right, right)
        except (OSError, ValueError, AttributeError) as exc:
            self._lost(f"write failed: {exc}")
            raise BackendError(self._gone_message()) from None
        # Only a write that changed something answers a sample: a periodic iteration that
        # repeats the command writes nothing.
        if wrote and self.instrument and self._arrival_ns:
            self.latencies_ns.append(time.perf_counter_ns() - self._arrival_ns)
            self._arrival_ns = 0

    def stop_motors(self) -> None:
        self.last_motors = (0.0, 0.0)
        if self.board is None:
            return  # a board gone stale may still hear it; a closed port fails, quietly
        try:
            self._written.clear()  # whatever was written before, write the stop in full
            self._write(self.wiring.left, 0.0)
            self._write(self.wiring.right, 0.0)
        except Exception:  # stopping is best effort and must never raise
            log.debug("writing a stop to %s failed", self.port, exc_info=True)

    async def close(self) -> None:
        self.last_motors = (0.0, 0.0)
        if self.state in ("idle", "closed"):
            self.state = "closed"
            return
        self.state = "closed"
        watch, self._watch = self._watch, None
        if watch is not None:
            watch.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await watch
        self.stop_motors()
        loop = asyncio.get_running_loop()
        await loop.run_in_executor(None, self._shut)
        self._publish_link("down")

    def drain_events(self) -> list[BackendEvent]:
        out, self._events = self._events, []
        return out

    def summary(self) -> dict[str, Any]:
        link: dict[str, Any] = {
            "state": "down" if self.lost_reason is not None else self.state,
            "samples": self.samples,
            "analog_rate_hz": round(self.analog_rate_hz(), 1),
            "encoder_edges": self.edges,
        }
        if self.lost_reason is not None:
            link["lost"] = self.lost_reason
        return {"link": link}

    def header(self) -> dict[str, Any]:
        info = self.info
        return {
            "type": self.kind,
            "port": self.port,
            "baud": self.baud,
            "sampling_interval_ms": self.sampling_ms,
            "firmware": None if info is None else info.describe(),
        }

    def device_reports(self) -> tuple[int, float]:
        """Samples acted on since :meth:`open`, and the seconds from the first to the last
        (the conformance suite's reference). Firmata reports carry no time of the board's:
        these are their arrival times."""
        return self.samples, self._last_sample_at - self._first_sample_at

    def analog_rate_hz(self) -> float:
        """Whole samples per second since the first (the rate the board holds)."""
        span = self._last_sample_at - self._first_sample_at
        return (self.samples - 1) / span if span > 0 else 0.0

    # Starting and stopping (in a worker thread: pyserial and pyfirmata2 block) -------------

    def _start(self) -> None:
        from subsume.backends.firmata.client import Reader, connect

        board, info = connect(self.port, self.baud, self.settings.start_timeout_s)
        self.board, self.info = board, info
        problems = mode_problems(self.wiring.needs, info.pins)
        if problems:
            raise ConfigError([self._located(loc, msg) for loc, msg in problems])
        self._set_modes(info.pins)
        self._reader = Reader(board, self._reader_ended)
        self._reader.start()

    def _located(self, loc: tuple[str | int, ...], message: str) -> str:
        message = f"on the board at {self.port} ({self.info.describe()}), {message}"
        if self.robot_file is not None and self.robot_file.is_file():
            from subsume.schema.loader import read_document

            return read_document(self.robot_file).problem(loc, message)
        return f"{'.'.join(map(str, loc))}: {message}"

    def _set_modes(self, pins: list[PinCaps]) -> None:
        import pyfirmata2  # type: ignore[import-untyped]

        board = self.board
        modes = {
            "input": pyfirmata2.INPUT,
            "pullup": pyfirmata2.INPUT_PULLUP,
            "output": pyfirmata2.OUTPUT,
            "pwm": pyfirmata2.PWM,
        }
        channel_of = {p.pin: p.channel for p in pins}
        analog: set[int] = set()
        for sensor, plan in zip(self._sensors, self.wiring.sensors, strict=True):
            if sensor.board_input == "analog":
                sensor.sources = tuple(int(channel_of[p] or 0) for p in plan.pins)
                analog.update(sensor.sources)
        self._closing_channel = max(analog, default=-1)
        # Channels nobody reads stop reporting (a host before us may have left them on).
        for ch in range(len(board.analog)):
            if ch not in analog:
                board.sp.write(bytes((0xC0 | ch, 0)))
        for need in self.wiring.needs:
            if need.mode == "analog":
                continue
            pin = board.digital[need.number]
            if need.mode in ("input", "pullup"):
                pin.register_callback(self._digital_callback(need.number))
            pin.mode = modes[need.mode]
        for sensor in self._sensors:
            if sensor.board_input == "analog":
                for ch in sensor.sources:
                    board.analog[ch].register_callback(self._analog_callback(ch))
                    board.analog[ch].enable_reporting()
        self.stop_motors()
        board.setSamplingInterval(self.sampling_ms)
        if not analog:
            self._first.set()  # nothing to wait for: the digital inputs report on change

    def _shut(self) -> None:
        reader, self._reader = self._reader, None
        board = self.board
        if reader is not None:
            reader.stop()
            reader.join(CLOSE_WAIT_S)
        if board is not None:
            with contextlib.suppress(Exception):
                if self.lost_reason is None:
                    for sensor in self._sensors:
                        if sensor.board_input == "analog":
                            for ch in sensor.sources:
                                board.sp.write(bytes((0xC0 | ch, 0)))
                board.sp.close()

    # The reader thread's side --------------------------------------------------------------

    def _analog_callback(self, channel: int) -> Any:
        closing = channel == self._closing_channel

        def on_value(value: float) -> None:
            self._analog[channel] = round(value * 1023)  # pyfirmata2 hands on value / 1023
            if closing:
                self._sample_closed()

        return on_value

    def _digital_callback(self, pin: int) -> Any:
        counter_of: dict[int, tuple[int | None]] = {}
        for sensor in self._sensors:
            if sensor.board_input == "counter":
                for i, p in enumerate(sensor.sources):
                    counter_of[p] = (None if sensor.direction is None else sensor.direction[i],)
        counts = self._counts
        levels = self._levels
        direction = counter_of.get(pin)

        def on_level(value: bool) -> None:
            was = levels.get(pin)
            levels[pin] = bool(value)
            if direction is not None and value and was is False:
                dpin = direction[0]
                up = True if dpin is None else levels.get(dpin, True)
                counts[pin] = counts.get(pin, 0) + (1 if up else -1)
                self.edges += 1

        return on_level

    def _sample_closed(self) -> None:
        arrival = time.perf_counter_ns()
        now = time.monotonic()
        if not self.samples:
            self._first_sample_at = now
        self.samples += 1
        self._last_sample_at = now
        if not self._first.is_set():
            self._first.set()
            return
        loop = self._loop
        if loop is not None and self.state == "up":
            with contextlib.suppress(RuntimeError):  # the loop closed under us
                loop.call_soon_threadsafe(self._publish, arrival)

    def _reader_ended(self, reason: str | None) -> None:
        if reason is None:
            return
        loop = self._loop
        if self.state == "starting" or loop is None:
            self.lost_reason = reason
            self._first.set()
            return
        with contextlib.suppress(RuntimeError):
            loop.call_soon_threadsafe(self._lost, reason)

    # The loop's side -------------------------------------------------------------------------

    def _raw(self, sensor: _Sensor) -> tuple[int, ...]:
        if sensor.board_input == "analog":
            analog = self._analog
            return tuple(analog.get(ch, 0) for ch in sensor.sources)
        if sensor.board_input == "digital":
            levels = self._levels
            # Active low with the pull-up: a closed switch reads LOW, which is raw 1.
            return tuple(0 if levels.get(p, True) else 1 for p in sensor.sources)
        counts = self._counts
        return tuple(counts.get(p, 0) for p in sensor.sources)

    def _publish(self, arrival: int, *, initial: bool = False) -> None:
        if self.state != "up":
            return
        loop = self._loop
        assert loop is not None
        now = loop.time()
        if now <= self._last_stamp:
            now = math.nextafter(self._last_stamp, math.inf)
        self._last_stamp = now
        half = 0.5 * self.sampling_ms / 1000.0
        published = False
        for sensor in self._sensors:
            if initial or now + half >= sensor.due:
                sensor.signal.publish(sensor.convert(self._raw(sensor)), now)
                due = sensor.due + sensor.period_s
                sensor.due = due if due > now else now + sensor.period_s
                published = True
        if published:
            self._arrival_ns = arrival

    def _write(self, plan: MotorPlan, power: float) -> bool:
        """Write what changed of one motor's pins; False when nothing did."""
        duty, levels = plan.levels(power)
        if self._written.get(plan.pwm) == (duty, levels):
            return False
        board = self.board
        pwm = board.digital[plan.pwm]
        ports = []
        for pin_number, level in zip(plan.direction, levels, strict=True):
            pin = board.digital[pin_number]
            if pin.value is not level:
                pin.value = level
                if pin.port not in ports:
                    ports.append(pin.port)
        # Slowing down, the duty goes first; speeding up, the direction does.
        if duty == 0:
            _pwm_write(pwm, 0)
        for port in ports:
            port.write()  # one message per port for every direction pin on it
        if duty:
            _pwm_write(pwm, duty)
        self._written[plan.pwm] = (duty, levels)
        return True

    async def _watch_link(self) -> None:
        """Ends the link when no sample came for ``stale_after_s`` (a hung board)."""
        if self._closing_channel < 0:
            return
        stale = self.settings.stale_after_s
        while self.state == "up":
            await asyncio.sleep(min(stale / 4, 0.1))
            silent = time.monotonic() - self._last_sample_at
            if silent > stale and self.state == "up":
                self._lost(f"no analog report for {silent:.2f} s")

    def _lost(self, reason: str) -> None:
        if self.lost_reason is not None or self.state != "up":
            return
        self.lost_reason = reason
        self.state = "down"
        self._publish_link("down")
        self._event("link_down", reason=reason)
        # Info, not a warning: the run ends on it, with the reason in its one line.
        log.info("Firmata board on %s gone (%s)", self.port, reason)

    def _gone_message(self) -> str:
        return (
            f"the Firmata board on {self.port} is gone ({self.lost_reason}); the run is"
            " stopped: is it plugged in and powered?"
        )

    def _publish_link(self, value: str) -> None:
        link = self._link
        if link is not None and link.value != value:
            loop = self._loop
            link.publish(value, loop.time() if loop is not None else 0.0)

    def _event(self, kind: str, **data: Any) -> None:
        now = self._loop.time() if self._loop is not None else 0.0
        self._events.append(BackendEvent(now, kind, {"port": self.port, **data}))


def _pwm_write(pin: Any, duty: int) -> None:
    pin.value = None  # pyfirmata2 skips a write of the value it holds (compared by identity)
    pin.write(duty / 255.0)


def query_board(port: str, baud: int, timeout_s: float) -> list[PinCaps]:
    """Every pin of the board on ``port`` with its modes and analog channel (``check --pins``)."""
    from subsume.backends.firmata.client import connect

    board, info = connect(port, baud, timeout_s)
    try:
        pins: list[PinCaps] = info.pins
        return pins
    finally:
        with contextlib.suppress(Exception):
            board.sp.close()
