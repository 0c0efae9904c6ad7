"""The serial backend: a robot's microcontroller over USB serial, in real time.

It speaks wire protocol v2 (``docs/serial-protocol.md``) through pyserial and
pyserial-asyncio-fast. ``docs/serial-backend.md`` describes its link states and rules; in
short:

* **open**: HELLO request (repeated) → the device's manifest (one or more MANIFEST frames),
  compared with the robot file: any difference refuses to drive, one line per difference, and
  a protocol-v1 device is refused by name → CONFIG (repeated) → ACK → first SENSORS.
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
import time
from collections.abc import Callable, Coroutine
from typing import Any, ClassVar

from subsume.backends.base import Backend, BackendEvent
from subsume.backends.serial.config import SerialBackendConfig
from subsume.backends.serial.link import LinkProtocol, open_port, quiet_transport_errors
from subsume.backends.serial.protocol import (
    TYPE_CONFIG,
    Ack,
    Config,
    HelloRequest,
    LengthError,
    Motor,
)
from subsume.backends.serial.protocol import Hello as HelloV1
from subsume.backends.serial.protocol_v2 import (
    PROTOCOL_VERSION,
    FrameDecoder,
    Manifest,
    ManifestAssembler,
    ManifestError,
    ManifestPart,
    Message,
    ReadingsLayout,
    Sensors,
    compare,
    encode_frame,
    manifest_for,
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
#: What a device answers a HELLO request with: its manifest, a v1 HELLO, or a bad manifest.
_Reply = Manifest | HelloV1 | ManifestError
# Phases besides the three link states: before open, in a handshake, after close.
_IDLE = "idle"
_HANDSHAKE = "handshake"
_CLOSED = "closed"


class _Connection:
    """One opened port, from open to connection_lost; a reconnect makes a new one."""

    __slots__ = ("ack", "acked", "assembler", "hello", "lost", "transport")

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self.transport: asyncio.Transport | None = None
        self.hello: asyncio.Future[_Reply] = loop.create_future()
        self.assembler = ManifestAssembler()
        self.ack: asyncio.Future[None] = loop.create_future()
        self.lost: asyncio.Future[str] = loop.create_future()
        #: True once CONFIG was acknowledged: SENSORS before that are ignored.
        self.acked = False

    def writable(self) -> bool:
        return self.transport is not None and not self.transport.is_closing()


class _Channel:
    """One robot sensor fed from a SENSORS frame, published at the sensor's own rate.

    ``counter`` channels (tick counts) are rebased across device resets so the published
    count stays continuous; ``offset`` and ``last`` hold that per element.
    """

    __slots__ = ("convert", "counter", "due", "index", "last", "offset", "period_s", "signal")

    def __init__(
        self,
        index: int,
        signal: Signal[Any],
        period_s: float,
        convert: Converter,
        *,
        counter: bool,
    ) -> None:
        self.index = index
        self.signal = signal
        self.period_s = period_s
        self.convert = convert
        self.counter = counter
        self.offset: tuple[int, ...] | None = None
        self.last: tuple[int, ...] | None = None
        self.due = -math.inf


class SerialBackend(Backend):
    """A robot on a serial port, speaking wire protocol v2.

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
        #: The device's manifest, once a handshake got one that agrees with the robot file.
        self.manifest: Manifest | None = None
        self.instrument = instrument
        self.latencies_ns: list[int] = []
        #: Readings the robot file expects that did not match the manifest's layout.
        self.layout_errors = 0
        try:
            self.expected = manifest_for(config, motor_timeout_ms=settings.motor_timeout_ms)
        except ValueError as exc:
            raise BackendError(
                f"robot '{config.robot}' cannot run over serial protocol v2: {exc}"
            ) from None
        self._layout = ReadingsLayout(self.expected.sensors)
        #: When instrumented: ``perf_counter_ns`` of the latest SENSORS frame's arrival.
        self.last_arrival_ns = 0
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
        #: SENSORS reports acted on since open(), and the device time they spanned.
        self._reports = 0
        self._report_span_s = 0.0
        self._device_s = -math.inf
        self._rebase_counters = False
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
        for index, channel in enumerate(self.expected.sensors):
            cfg = self.config.sensors[channel.name]
            self._channels.append(
                _Channel(
                    index,
                    bus[channel.name],
                    1.0 / cfg.rate_hz,
                    cfg.converter(self.config.body),
                    counter=channel.unit == "ticks",
                )
            )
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
        self._reports = 0
        self._report_span_s = 0.0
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
        link["layout_errors"] = self.layout_errors
        link["state"] = self._final_state or self._link_state()
        return {"link": link}

    def header(self) -> dict[str, Any]:
        manifest = self.manifest
        return {
            "type": self.kind,
            "port": self.port,
            "baud": self.baud,
            "protocol": PROTOCOL_VERSION,
            "report_period_ms": self.settings.report_period_ms,
            "motor_timeout_ms": self.settings.motor_timeout_ms,
            "firmware": None if manifest is None else _firmware(manifest),
            "capabilities": None if manifest is None else manifest.capabilities,
            "manifest_hash": None if manifest is None else f"{manifest.hash:08x}",
        }

    def device_reports(self) -> tuple[int, float]:
        """The device's SENSORS reports acted on since :meth:`open`, and the seconds of the
        device's clock from the first to the last (the conformance suite's reference)."""
        return self._reports, self._report_span_s

    @property
    def link_state(self) -> str:
        """``"up"``, ``"stale"`` or ``"down"``."""
        return self._link_state()

    # Connecting ----------------------------------------------------------------------------

    async def _connect(self) -> _Connection:
        loop = asyncio.get_running_loop()
        conn = _Connection(loop)
        conn.transport = await self._open_transport(lambda: LinkProtocol(self, conn))
        # The device's seq restarts after a reset; partial bytes belong to the old stream.
        self.decoder.reset()
        # Before any byte of the new stream: its first SENSORS publishes every sensor.
        self._last_sensors = -math.inf
        self._device_s = -math.inf
        for ch in self._channels:
            ch.due = -math.inf
        self._rebase_counters = True
        self._first_sensors = loop.create_future()
        self._conn = conn
        return conn

    async def _open_transport(
        self, protocol_factory: Callable[[], asyncio.Protocol]
    ) -> asyncio.Transport:
        """Open the port; the firmware backend connects to an emulated board's UART instead."""
        return await open_port(self.port, self.baud, protocol_factory)

    async def _handshake(self, conn: _Connection) -> None:
        """HELLO, manifest check, CONFIG, ACK, first SENSORS; raise BackendError with the step
        that failed (a manifest that disagrees with the robot file: one line per difference)."""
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
        self.manifest = self._check_device(conn.hello.result())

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

    def _check_device(self, reply: _Reply) -> Manifest:
        """The device's manifest if it agrees with the robot file; else a BackendError."""
        port = self.port
        if isinstance(reply, HelloV1):
            raise BackendError(
                f"{port} speaks serial protocol v1 (firmware {reply.fw_major}.{reply.fw_minor},"
                f" no manifest), but this host speaks v{PROTOCOL_VERSION}: flash firmware"
                " whose HELLO carries a manifest (docs/serial-protocol.md)"
            )
        if isinstance(reply, ManifestError):
            raise BackendError(f"{port} sent a manifest that is not valid: {reply}")
        differences = compare(self.expected, reply)
        if differences:
            lines = "\n".join(f"  {d}" for d in differences)
            raise BackendError(
                f"the device on {port} does not match robot '{self.config.robot}'; not"
                f" driving it:\n{lines}"
            )
        return reply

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
        manifest = self.manifest
        firmware = None if manifest is None else _firmware(manifest)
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
            elif isinstance(msg, ManifestPart):
                try:
                    manifest = conn.assembler.add(msg)
                except ManifestError as error:
                    if not conn.hello.done():
                        conn.hello.set_result(error)
                    continue
                if manifest is not None and not conn.hello.done():
                    conn.hello.set_result(manifest)
            elif isinstance(msg, HelloV1):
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
        try:
            raws = self._layout.unpack(msg.readings)
        except LengthError:
            # Not the layout the manifest promised: drop it (counted) rather than guess.
            self.layout_errors += 1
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
        rebase = self._rebase_counters
        self._rebase_counters = False
        # Each sensor's rate is kept on the device's clock, which a busy host cannot bend: a
        # report late on arrival still publishes what was due when the device made it.
        device_s = msg.device_time_ms / 1000.0
        if device_s < self._device_s:  # the device's clock restarted (a reset) or wrapped
            for ch in self._channels:
                ch.due = -math.inf
        elif self._device_s > -math.inf:
            self._report_span_s += device_s - self._device_s
        self._device_s = device_s
        self._reports += 1
        # Publish each sensor at its own rate: due within half a report period means now.
        half = 0.5 * self.report_period_s
        for ch in self._channels:
            raw = raws[ch.index]
            if ch.counter:
                raw = _rebased(ch, raw, rebase)
            if device_s + half >= ch.due:
                ch.signal.publish(ch.convert(raw), now)
                due = ch.due + ch.period_s
                ch.due = due if due > device_s else device_s + ch.period_s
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

    def _unquiet(self) -> None:
        restore, self._restore_handler = self._restore_handler, None
        if restore is not None:
            restore()


def _firmware(manifest: Manifest) -> str:
    major, minor = manifest.fw_version
    return f"{manifest.firmware_id} {major}.{minor}"


def _rebased(ch: _Channel, raw: tuple[int, ...], rebase: bool) -> tuple[int, ...]:
    """A tick count kept continuous across reconnects (a device reset restarts it at 0)."""
    if rebase:
        last = ch.last
        ch.offset = None if last is None else tuple(a - b for a, b in zip(last, raw, strict=True))
    offset = ch.offset
    if offset is not None:
        raw = tuple(a + b for a, b in zip(raw, offset, strict=True))
    ch.last = raw
    return raw
