"""The serial backend: a robot's microcontroller over USB serial, in real time.

It speaks wire protocol v1 (``docs/serial-protocol.md``) through pyserial and
pyserial-asyncio-fast. ``docs/serial-backend.md`` describes its link states and rules; in
short:

* **open**: HELLO request (repeated) → HELLO → CONFIG (repeated) → ACK → first SENSORS.
* **up**: each SENSORS frame is calibrated per sensor and published; :meth:`set_motors` writes
  a MOTOR frame at once; a SENSORS frame with no MOTOR written since the one before repeats
  the held command, so the firmware's motor timeout never fires while the host is alive.
* **stale**: no SENSORS for ``stale_after_periods`` report periods: a stop frame goes out and
  every command is replaced by a stop until SENSORS resume. Stale for
  :data:`STALE_RESET_S` more and the port is closed and reopened, as after an unplug.
* **down**: the port failed or vanished: reconnect with exponential backoff, wait for HELLO,
  CONFIG again, then up. Decoder counters carry on across reconnects.

The ``link`` signal carries ``"up"``, ``"stale"`` or ``"down"`` for behaviours that care.
"""

from __future__ import annotations

import asyncio
import logging
import math
import operator
import time
from collections.abc import Callable, Coroutine
from typing import Any, ClassVar

from subsume.backends.base import Backend, BackendEvent
from subsume.backends.serial.config import SerialBackendConfig
from subsume.backends.serial.link import (
    LinkProtocol,
    SensorSlot,
    channel_layout,
    open_port,
    quiet_transport_errors,
)
from subsume.backends.serial.protocol import (
    CAP_ENCODER,
    PROTOCOL_VERSION,
    TYPE_CONFIG,
    Ack,
    Config,
    FrameDecoder,
    Hello,
    HelloRequest,
    Message,
    Motor,
    Sensors,
    encode_frame,
)
from subsume.config.robot import RobotConfig
from subsume.errors import BackendError, UsageError
from subsume.sensors.base import Converter
from subsume.signals import Signal, SignalBus

__all__ = ["LINK_DOWN", "LINK_STALE", "LINK_UP", "SerialBackend"]

log = logging.getLogger("subsume.serial")

LINK_UP = "up"
LINK_STALE = "stale"
LINK_DOWN = "down"

#: Resend a HELLO request this often until HELLO comes (the board may still be booting).
HELLO_RETRY_S = 0.25
#: Resend CONFIG this often until its ACK comes.
CONFIG_RETRY_S = 0.25
#: A link stale this long past the stale mark is treated as lost: close, reopen, handshake.
STALE_RESET_S = 1.0
#: A held command is repeated only this long (or 3 control periods, if longer) after the last
#: set_motors call: a host whose control loop stopped calling must not keep the robot driving.
HOLD_S = 1.0
#: How long close() waits for the port to flush and close before abandoning it.
CLOSE_WAIT_S = 1.0

_STOP = Motor.stop()
# Phases besides the three link states: before open, in a handshake, after close.
_IDLE = "idle"
_HANDSHAKE = "handshake"
_CLOSED = "closed"


class _Connection:
    """One opened port, from open to connection_lost; a reconnect makes a new one."""

    __slots__ = ("ack", "acked", "hello", "lost", "transport")

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self.transport: asyncio.Transport | None = None
        self.hello: asyncio.Future[Hello] = loop.create_future()
        self.ack: asyncio.Future[None] = loop.create_future()
        self.lost: asyncio.Future[str] = loop.create_future()
        #: True once CONFIG was acknowledged: SENSORS before that are ignored.
        self.acked = False

    def writable(self) -> bool:
        return self.transport is not None and not self.transport.is_closing()


class _Channel:
    """One robot sensor fed from a SENSORS frame, published at the sensor's own rate."""

    __slots__ = ("convert", "due", "period_s", "signal", "slot")

    def __init__(
        self, slot: SensorSlot, signal: Signal[Any], period_s: float, convert: Callable[..., Any]
    ) -> None:
        self.slot = slot
        self.signal = signal
        self.period_s = period_s
        self.convert = convert
        self.due = -math.inf


class SerialBackend(Backend):
    """A robot on a serial port, speaking wire protocol v1.

    ``instrument=True`` records, for each SENSORS frame acted on, the nanoseconds from its
    arrival in ``data_received`` to the next MOTOR frame :meth:`set_motors` writes
    (:attr:`latencies_ns`); off, the hot path takes no timestamps.
    """

    kind: ClassVar[str] = "serial"
    virtual_time: ClassVar[bool] = False

    def __init__(
        self,
        config: RobotConfig,
        port: str,
        *,
        baud: int | None = None,
        settings: SerialBackendConfig | None = None,
        instrument: bool = False,
    ) -> None:
        super().__init__()
        if settings is None:
            backend = config.backend
            settings = backend if isinstance(backend, SerialBackendConfig) else None
            settings = settings or SerialBackendConfig()
        self.config = config
        self.settings = settings
        self.port = port
        self.baud = baud or settings.baud
        self.report_period_s = settings.report_period_ms / 1000.0
        self.stale_after_s = settings.stale_after_periods * self.report_period_s
        self.decoder = FrameDecoder()
        self.reconnects = 0
        self.stale_events = 0
        self.hello: Hello | None = None
        self.instrument = instrument
        self.latencies_ns: list[int] = []
        #: When instrumented: ``perf_counter_ns`` of the latest SENSORS frame's arrival.
        self.last_arrival_ns = 0
        self._slots = channel_layout(config)
        self._channels: list[_Channel] = []
        self._link: Signal[str] | None = None
        self._phase = _IDLE
        self._final_state: str | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._conn: _Connection | None = None
        self._tx_seq = 0
        self._command = _STOP
        self._command_at = -math.inf
        self._hold_s = max(HOLD_S, 3.0 / config.motor.rate_hz)
        self._motor_since_sensors = False
        self._last_sensors = -math.inf
        self._last_stamp = -math.inf
        self._encoder_offset = 0
        self._encoder_last: int | None = None
        self._rebase_encoder = False
        self._arrival_ns = 0
        self._first_sensors: asyncio.Future[None] | None = None
        self._watch: asyncio.TimerHandle | None = None
        self._tasks: set[asyncio.Task[None]] = set()
        self._events: list[BackendEvent] = []
        self._restore_handler: Callable[[], None] | None = None

    @classmethod
    def from_config(
        cls,
        config: RobotConfig,
        *,
        port: str | None,
        baud: int | None,
        settings: SerialBackendConfig | None = None,
    ) -> SerialBackend:
        """The backend for a robot file, the port and baud from the command line or the file."""
        if settings is None:
            backend = config.backend
            settings = backend if isinstance(backend, SerialBackendConfig) else None
        settings = settings or SerialBackendConfig()
        port = port or settings.port
        if not port:
            raise UsageError("no serial port given: use --port PATH")
        if baud is not None and baud <= 0:
            raise UsageError(f"--baud must be a positive number, not {baud}")
        return cls(config, port, baud=baud or settings.baud, settings=settings)

    # Backend interface ---------------------------------------------------------------------

    def attach(self, bus: SignalBus) -> None:
        super().attach(bus)
        self._channels = []
        for slot in self._slots:
            cfg = self.config.sensors[slot.name]
            raw_to_value = cfg.converter(self.config.body)
            convert: Callable[[Sensors], Any]
            if slot.kind == "encoder":
                convert = self._encoder_converter(raw_to_value)
            else:
                convert = _converter(raw_to_value, slot)
            self._channels.append(_Channel(slot, bus[slot.name], 1.0 / cfg.rate_hz, convert))
        if "link" in bus:
            self._link = bus["link"]
        else:
            self._link = bus.add(Signal("link", LINK_DOWN))

    async def open(self) -> None:
        if self._phase not in (_IDLE, _CLOSED):
            raise BackendError(f"the serial backend on {self.port} is already open")
        loop = asyncio.get_running_loop()
        self._loop = loop
        self._phase = _HANDSHAKE
        self._final_state = None
        self._restore_handler = quiet_transport_errors(loop)
        try:
            conn = await self._connect()
            try:
                await self._handshake(conn)
            except BaseException:
                await self._close_conn(conn, send_stop=False)
                raise
        except BaseException:
            self._phase = _CLOSED
            self._unquiet()
            raise
        self._link_up(reconnect=False)

    def set_motors(self, left: float, right: float) -> None:
        self.last_motors = (left, right)
        command = Motor.from_powers(left, right)
        self._command = command
        loop = self._loop
        if loop is not None:
            self._command_at = loop.time()
        conn = self._conn
        phase = self._phase
        if conn is None or conn.transport is None:
            return
        if phase == LINK_UP:
            self._write_motor(conn.transport, command, reaction=True)
        elif phase == LINK_STALE:
            self._write_motor(conn.transport, _STOP, reaction=False)

    def stop_motors(self) -> None:
        try:
            self.last_motors = (0.0, 0.0)
            self._command = _STOP
            conn = self._conn
            if conn is not None and conn.transport is not None and conn.writable():
                self._write_motor(conn.transport, _STOP, reaction=False)
        except Exception:  # stopping is best effort and must never raise
            log.debug("writing a stop frame to %s failed", self.port, exc_info=True)

    async def close(self) -> None:
        if self._phase in (_IDLE, _CLOSED):
            self.last_motors = (0.0, 0.0)
            self._command = _STOP
            self._phase = _CLOSED
            return
        self._final_state = self._link_state()
        self._phase = _CLOSED
        self.last_motors = (0.0, 0.0)
        self._command = _STOP
        self._cancel_watch()
        tasks = list(self._tasks)
        for task in tasks:
            task.cancel()
        # Their own cancellation is expected; a cancellation of close() itself still raises.
        await asyncio.gather(*tasks, return_exceptions=True)
        conn, self._conn = self._conn, None
        try:
            if conn is not None:
                await self._close_conn(conn, send_stop=True)
        finally:
            self._publish_link(LINK_DOWN)
            self._unquiet()

    def drain_events(self) -> list[BackendEvent]:
        out, self._events = self._events, []
        return out

    def summary(self) -> dict[str, Any]:
        link: dict[str, Any] = self.decoder.counters()
        link["reconnects"] = self.reconnects
        link["stale_events"] = self.stale_events
        link["state"] = self._final_state or self._link_state()
        return {"link": link}

    def header(self) -> dict[str, Any]:
        hello = self.hello
        return {
            "type": self.kind,
            "port": self.port,
            "baud": self.baud,
            "report_period_ms": self.settings.report_period_ms,
            "motor_timeout_ms": self.settings.motor_timeout_ms,
            "firmware": None if hello is None else f"{hello.fw_major}.{hello.fw_minor}",
            "capabilities": None if hello is None else hello.capabilities,
        }

    @property
    def link_state(self) -> str:
        """``"up"``, ``"stale"`` or ``"down"``."""
        return self._link_state()

    # Connecting ----------------------------------------------------------------------------

    async def _connect(self) -> _Connection:
        loop = asyncio.get_running_loop()
        conn = _Connection(loop)
        conn.transport = await open_port(self.port, self.baud, lambda: LinkProtocol(self, conn))
        # The device's seq restarts after a reset; partial bytes belong to the old stream.
        self.decoder.reset()
        # Before any byte of the new stream: its first SENSORS publishes every sensor.
        self._last_sensors = -math.inf
        for ch in self._channels:
            ch.due = -math.inf
        self._rebase_encoder = True
        self._first_sensors = loop.create_future()
        self._conn = conn
        return conn

    async def _handshake(self, conn: _Connection) -> None:
        """HELLO, CONFIG, ACK, first SENSORS; raise BackendError with the step that failed."""
        loop = asyncio.get_running_loop()
        port = self.port
        timeout = self.settings.hello_timeout_s
        deadline = loop.time() + timeout
        while not conn.hello.done():
            remaining = deadline - loop.time()
            if remaining <= 0:
                raise BackendError(
                    f"no HELLO from {port} within {timeout:g} s: is the firmware flashed and"
                    " the baud rate right?"
                )
            self._write(conn, HelloRequest())
            await self._wait(conn, conn.hello, min(HELLO_RETRY_S, remaining))
        hello = conn.hello.result()
        self._check_hello(hello)
        self.hello = hello

        config = Config(self.settings.report_period_ms, self.settings.motor_timeout_ms)
        deadline = loop.time() + timeout
        while not conn.ack.done():
            remaining = deadline - loop.time()
            if remaining <= 0:
                raise BackendError(f"{port} sent HELLO but did not acknowledge CONFIG")
            self._write(conn, config)
            await self._wait(conn, conn.ack, min(CONFIG_RETRY_S, remaining))

        # open() promises a first reading of every sensor: wait for the first SENSORS.
        first = self._first_sensors
        assert first is not None
        try:
            await self._wait(conn, first, max(timeout, 5 * self.report_period_s))
        finally:
            self._first_sensors = None
        if not first.done():
            raise BackendError(f"{port} acknowledged CONFIG but sends no SENSORS")

    async def _wait(self, conn: _Connection, fut: asyncio.Future[Any], timeout: float) -> None:
        """Wait for ``fut`` up to ``timeout``; raise BackendError if the port goes meanwhile."""
        await asyncio.wait((fut, conn.lost), timeout=timeout, return_when=asyncio.FIRST_COMPLETED)
        if conn.lost.done() and not fut.done():
            raise BackendError(f"lost {self.port} during the handshake: {conn.lost.result()}")

    def _check_hello(self, hello: Hello) -> None:
        port = self.port
        if hello.fw_major != PROTOCOL_VERSION:
            raise BackendError(
                f"{port} runs firmware {hello.fw_major}.{hello.fw_minor}, which does not speak"
                f" serial protocol v{PROTOCOL_VERSION}: flash firmware/robot4 or a compatible one"
            )
        have = {"light": hello.light_count, "range": hello.range_count, "encoder": 1}
        need = {"light": 0, "range": 0, "encoder": 0}
        for slot in self._slots:
            need[slot.kind] = max(need[slot.kind], slot.first + slot.count)
        for kind in ("light", "range"):
            if need[kind] > have[kind]:
                raise BackendError(
                    f"the robot file needs {need[kind]} {kind} sensor(s) but the firmware on"
                    f" {port} has {have[kind]}"
                )
        if need["encoder"] and not hello.capabilities & CAP_ENCODER:
            raise BackendError(
                f"the robot file has a wheel encoder but the firmware on {port} counts no"
                " encoder ticks"
            )

    async def _close_conn(self, conn: _Connection, *, send_stop: bool) -> None:
        """Close one connection, a stop frame first if asked, and wait until it is closed."""
        if self._conn is conn:
            self._conn = None
        transport = conn.transport
        if transport is None:
            return
        if not transport.is_closing():
            if send_stop:
                self._write_motor(transport, _STOP, reaction=False)
            # close() writes what is buffered, drains the port (tcdrain), then closes it.
            transport.close()
        try:
            await asyncio.wait_for(asyncio.shield(conn.lost), CLOSE_WAIT_S)
        except TimeoutError:
            transport.abort()

    # The link states -------------------------------------------------------------------------

    def _link_state(self) -> str:
        phase = self._phase
        return phase if phase in (LINK_UP, LINK_STALE) else LINK_DOWN

    def _publish_link(self, state: str) -> None:
        link = self._link
        if link is not None and link.value != state:
            loop = self._loop
            link.publish(state, loop.time() if loop is not None else 0.0)

    def _event(self, kind: str, **data: Any) -> None:
        now = self._loop.time() if self._loop is not None else 0.0
        self._events.append(BackendEvent(now, kind, {"port": self.port, **data}))

    def _link_up(self, *, reconnect: bool) -> None:
        self._phase = LINK_UP
        self._publish_link(LINK_UP)
        hello = self.hello
        firmware = None if hello is None else f"{hello.fw_major}.{hello.fw_minor}"
        self._event("link_up", firmware=firmware, reconnect=reconnect)
        self._arm_watch(self._last_sensors + self.stale_after_s)

    def _link_down(self, reason: str, old: _Connection | None = None) -> None:
        """The port is gone (or given up): stop watching, tell everyone, start reconnecting.

        ``old`` is a connection still open that the reconnect closes first.
        """
        self._cancel_watch()
        self._phase = LINK_DOWN
        self._publish_link(LINK_DOWN)
        self._event("link_down", reason=reason)
        log.warning("serial link on %s down (%s); reconnecting", self.port, reason)
        self._spawn(self._reconnect(old))

    def _spawn(self, coro: Coroutine[Any, Any, None]) -> None:
        assert self._loop is not None
        task = self._loop.create_task(coro)
        self._tasks.add(task)
        task.add_done_callback(self._task_done)

    def _task_done(self, task: asyncio.Task[None]) -> None:
        self._tasks.discard(task)
        if not task.cancelled() and task.exception() is not None:
            # Nobody awaits these tasks: say what broke instead of dying silently.
            log.error("serial link task on %s failed: %r", self.port, task.exception())

    def _arm_watch(self, when: float) -> None:
        self._cancel_watch()
        assert self._loop is not None
        self._watch = self._loop.call_at(when, self._check_stale)

    def _cancel_watch(self) -> None:
        if self._watch is not None:
            self._watch.cancel()
            self._watch = None

    def _check_stale(self) -> None:
        """The watchdog: re-armed lazily at the next possible stale mark, never per frame."""
        self._watch = None
        loop = self._loop
        if loop is None:
            return
        now = loop.time()
        silent = now - self._last_sensors
        # call_at may fire up to the clock's resolution early.
        mark = self.stale_after_s - 1e-4
        if self._phase == LINK_UP:
            if silent >= mark:
                self._go_stale(silent)
                self._arm_watch(self._last_sensors + self.stale_after_s + STALE_RESET_S)
            else:
                self._arm_watch(self._last_sensors + self.stale_after_s)
        elif self._phase == LINK_STALE:
            if silent >= mark + STALE_RESET_S:
                conn, self._conn = self._conn, None
                self._link_down(f"no SENSORS for {silent:.2f} s", old=conn)
            else:
                self._arm_watch(self._last_sensors + self.stale_after_s + STALE_RESET_S)

    def _go_stale(self, silent: float) -> None:
        self._phase = LINK_STALE
        self.stale_events += 1
        self._publish_link(LINK_STALE)
        self._event("link_stale", silent_s=round(silent, 4))
        log.warning("serial link on %s stale: no SENSORS for %.0f ms", self.port, silent * 1e3)
        conn = self._conn
        if conn is not None and conn.transport is not None and conn.writable():
            self._write_motor(conn.transport, _STOP, reaction=False)

    async def _reconnect(self, old: _Connection | None) -> None:
        if old is not None:
            # Closed (and its lock released) before the port is opened again.
            await self._close_conn(old, send_stop=True)
        first, longest = self.settings.reconnect_backoff_s
        delay = max(first, 0.0)
        while self._phase == LINK_DOWN:
            await asyncio.sleep(delay)
            delay = min(max(delay * 2.0, 0.01), max(longest, first))
            try:
                conn = await self._connect()
            except BackendError as exc:
                log.debug("reconnect to %s failed: %s", self.port, exc)
                continue
            self._phase = _HANDSHAKE
            try:
                await self._handshake(conn)
            except BackendError as exc:
                log.debug("handshake with %s failed: %s", self.port, exc)
                self._phase = LINK_DOWN
                await self._close_conn(conn, send_stop=False)
                continue
            except BaseException:
                await self._close_conn(conn, send_stop=False)
                raise
            self.reconnects += 1
            self._link_up(reconnect=True)
            return

    async def _reconfigure(self, conn: _Connection) -> None:
        """The device reset under us (SENSORS without ``configured``): CONFIG it again."""
        config = Config(self.settings.report_period_ms, self.settings.motor_timeout_ms)
        while self._conn is conn and not conn.acked and not conn.lost.done():
            self._write(conn, config)
            await asyncio.wait((conn.ack, conn.lost), timeout=CONFIG_RETRY_S)

    # Bytes in and out ------------------------------------------------------------------------

    def _write(self, conn: _Connection, msg: Message) -> None:
        transport = conn.transport
        if transport is not None and not transport.is_closing():
            transport.write(encode_frame(msg, self._tx_seq))
            self._tx_seq = (self._tx_seq + 1) & 0xFF

    def _write_motor(self, transport: asyncio.Transport, msg: Motor, *, reaction: bool) -> None:
        transport.write(encode_frame(msg, self._tx_seq))
        self._tx_seq = (self._tx_seq + 1) & 0xFF
        self._motor_since_sensors = True
        if reaction and self._arrival_ns:
            self.latencies_ns.append(time.perf_counter_ns() - self._arrival_ns)
            self._arrival_ns = 0

    def _on_data(self, conn: _Connection, data: bytes) -> None:
        arrival = time.perf_counter_ns() if self.instrument else 0
        if conn is not self._conn:
            return  # bytes from a port already given up
        latest: Sensors | None = None
        for frame in self.decoder.feed(data):
            msg = frame.message
            if isinstance(msg, Sensors):
                if conn.acked:
                    latest = msg
            elif isinstance(msg, Hello):
                if not conn.hello.done():
                    conn.hello.set_result(msg)
            elif isinstance(msg, Ack) and msg.acked_type == TYPE_CONFIG:
                conn.acked = True
                if not conn.ack.done():
                    conn.ack.set_result(None)
        # Several SENSORS in one read (after a stall) are one late reading: act on the newest.
        if latest is not None:
            self._on_sensors(conn, latest, arrival)

    def _on_sensors(self, conn: _Connection, msg: Sensors, arrival: int) -> None:
        if not msg.configured:
            # The device reset since our ACK (it forgets CONFIG): ignore it until re-acked.
            conn.acked = False
            conn.ack = asyncio.get_running_loop().create_future()
            self._event("device_reset")
            self._spawn(self._reconfigure(conn))
            return
        loop = self._loop
        assert loop is not None
        now = loop.time()
        if now <= self._last_stamp:  # two reads within the clock's resolution
            now = math.nextafter(self._last_stamp, math.inf)
        self._last_stamp = now
        self._last_sensors = now
        if self._phase == LINK_STALE:
            self._phase = LINK_UP
            self._publish_link(LINK_UP)
            self._event("link_up", firmware=None, reconnect=False, after="stale")
            self._arm_watch(now + self.stale_after_s)
        if self._rebase_encoder:
            self._rebase_encoder = False
            # Keep the published count continuous across reconnects (a reset restarts at 0).
            last = self._encoder_last
            self._encoder_offset = 0 if last is None else last - msg.encoder
        # Publish each sensor at its own rate: due within half a report period means now.
        half = 0.5 * self.report_period_s
        for ch in self._channels:
            if now + half >= ch.due:
                ch.signal.publish(ch.convert(msg), now)
                due = ch.due + ch.period_s
                ch.due = due if due > now else now + ch.period_s
        first = self._first_sensors
        if first is not None and not first.done():
            first.set_result(None)
        if self._phase == LINK_UP and conn.transport is not None:
            # The firmware stops the motors without MOTOR frames: if the control loop wrote
            # none since the previous SENSORS, repeat the held command (a stop once it is old).
            if not self._motor_since_sensors:
                held = self._command if now - self._command_at <= self._hold_s else _STOP
                self._write_motor(conn.transport, held, reaction=False)
            self._motor_since_sensors = False
        if arrival:
            self._arrival_ns = arrival
            self.last_arrival_ns = arrival

    def _on_lost(self, conn: _Connection, exc: Exception | None) -> None:
        reason = "port closed" if exc is None else (str(exc) or type(exc).__name__)
        if not conn.lost.done():
            conn.lost.set_result(reason)
        if conn is not self._conn:
            return
        self._conn = None
        if self._phase in (LINK_UP, LINK_STALE):
            self._link_down(reason)

    def _encoder_value(self, msg: Sensors) -> int:
        value = msg.encoder + self._encoder_offset
        self._encoder_last = value
        return value

    def _encoder_converter(self, raw_to_value: Converter) -> Callable[[Sensors], Any]:
        # The count is rebased across device resets (see _on_sensors) before the kind sees it.
        def convert(msg: Sensors) -> Any:
            return raw_to_value((self._encoder_value(msg),))

        return convert

    def _unquiet(self) -> None:
        restore, self._restore_handler = self._restore_handler, None
        if restore is not None:
            restore()


def _converter(raw_to_value: Converter, slot: SensorSlot) -> Callable[[Sensors], Any]:
    """This sensor's value from its channels of a SENSORS frame's ``slot.kind`` field."""
    lo, hi = slot.first, slot.first + slot.count
    channels = operator.attrgetter(slot.kind)

    def convert(msg: Sensors) -> Any:
        return raw_to_value(channels(msg)[lo:hi])

    return convert
