"""The serial backend: a robot's microcontroller over USB serial, in real time.

It speaks wire protocol v2 (``docs/serial-protocol.md``) through pyserial and
pyserial-asyncio-fast, and moves through the states of
:class:`~subsume.backends.serial.states.LinkState` (``docs/serial-backend.md``); in short:

* **handshake** (:mod:`~subsume.backends.serial.handshake`): HELLO request (repeated) → the
  device's manifest, compared with the robot file: any difference refuses to drive, one
  line per difference → CONFIG (repeated) → ACK → first SENSORS.
* **up**: each SENSORS frame is calibrated per sensor and published; :meth:`set_motors` writes
  a MOTOR frame at once; a SENSORS frame with no MOTOR written since the one before repeats
  the held command, so the firmware's motor timeout never fires while the host is alive.
* **stale** (:mod:`~subsume.backends.serial.staleness`): no SENSORS for
  ``stale_after_periods`` report periods: a stop frame goes out and every command is
  replaced by a stop until SENSORS resume. Stale for ``STALE_RESET_S`` more and the port is
  closed and reopened, as after an unplug.
* **down** (:mod:`~subsume.backends.serial.reconnect`): the port failed or vanished:
  reconnect with exponential backoff, handshake again, then up. Decoder counters carry on
  across reconnects.

The ``link`` signal carries ``"up"``, ``"stale"`` or ``"down"`` (:attr:`LinkState.reported`)
for behaviours that care.
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from collections.abc import Callable, Coroutine
from functools import partial
from typing import Any, ClassVar

from subsume.backends.base import Backend, BackendEvent
from subsume.backends.serial.channels import Channel, rebased
from subsume.backends.serial.framing import LengthError
from subsume.backends.serial.handshake import Connection, handshake, reconfigure
from subsume.backends.serial.link import LinkProtocol, open_port, quiet_transport_errors
from subsume.backends.serial.manifest import Manifest, ReadingsLayout, manifest_for, shown
from subsume.backends.serial.protocol import (
    PROTOCOL_VERSION,
    Config,
    FrameDecoder,
    Message,
    Motor,
    Sensors,
    encode_frame,
)
from subsume.backends.serial.reconnect import Backoff, retry
from subsume.backends.serial.settings import LinkSettings
from subsume.backends.serial.staleness import StaleWatch
from subsume.backends.serial.states import LinkState
from subsume.core.signals import Signal, SignalBus
from subsume.errors import BackendError, UsageError
from subsume.schema.robot import RobotConfig

__all__ = ["SerialBackend"]

log = logging.getLogger("subsume.serial")

#: A held command is repeated only this long (or 3 control periods, if longer) after the last
#: set_motors call: a host whose control loop stopped calling must not keep the robot driving.
HOLD_S = 1.0
#: How long close() waits for the port to flush and close before abandoning it.
CLOSE_WAIT_S = 1.0
#: Half the device clock's millisecond (SENSORS times are whole milliseconds): a sensor due
#: exactly half a report period after a report is due at that report. A 20 Hz sensor from
#: 50 Hz reports is such a tie every other time. Float rounding used to decide it, and when
#: it went to the later report the control step at the due instant saw the reading before.
TIE_S = 0.0005

_STOP = Motor.stop()


def _settings_of(config: RobotConfig, settings: LinkSettings | None) -> LinkSettings:
    """The given settings, else the robot file's (a serial ``backend:``), else the defaults."""
    if settings is not None:
        return settings
    backend = config.backend
    return backend if isinstance(backend, LinkSettings) else LinkSettings()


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
        settings: LinkSettings | None = None,
        instrument: bool = False,
    ) -> None:
        super().__init__()
        settings = _settings_of(config, settings)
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
        self._config_msg = Config(settings.report_period_ms, settings.motor_timeout_ms)
        #: When instrumented: ``perf_counter_ns`` of the latest SENSORS frame's arrival.
        self.last_arrival_ns = 0
        self._channels: list[Channel] = []
        self._link: Signal[str] | None = None
        self._state = LinkState.IDLE
        self._final_state: LinkState | None = None
        self._watch = StaleWatch(self.stale_after_s, on_stale=self._go_stale, on_lost=self._lost)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._conn: Connection | None = None
        self._tx_seq = 0
        self._command = _STOP
        self._command_at = -math.inf
        self._hold_s = max(HOLD_S, 3.0 / config.motor.rate_hz)
        self._motor_since_sensors = False
        self._last_stamp = -math.inf
        #: SENSORS reports acted on since open(), and the device time they spanned.
        self._reports = 0
        self._report_span_s = 0.0
        self._device_s = -math.inf
        self._rebase_counters = False
        self._arrival_ns = 0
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
        settings: LinkSettings | None = None,
    ) -> SerialBackend:
        """The backend for a robot file, the port and baud from the command line or the file."""
        settings = _settings_of(config, settings)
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
                Channel(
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
            self._link = bus.add(Signal("link", str(LinkState.DOWN)))

    async def open(self) -> None:
        if self._state not in (LinkState.IDLE, LinkState.CLOSED):
            raise BackendError(f"the serial backend on {self.port} is already open")
        loop = asyncio.get_running_loop()
        self._loop = loop
        self._state = LinkState.HANDSHAKE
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
            self._state = LinkState.CLOSED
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
        if conn is None or conn.transport is None:
            return
        state = self._state
        if state is LinkState.UP:
            self._write_motor(conn.transport, command, reaction=True)
        elif state is LinkState.STALE:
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
        self.last_motors = (0.0, 0.0)
        self._command = _STOP
        if self._state in (LinkState.IDLE, LinkState.CLOSED):
            self._state = LinkState.CLOSED
            return
        self._final_state = self._state.reported
        self._state = LinkState.CLOSED
        self._watch.stop()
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
            self._publish_link(LinkState.DOWN)
            self._unquiet()

    def drain_events(self) -> list[BackendEvent]:
        out, self._events = self._events, []
        return out

    def summary(self) -> dict[str, Any]:
        link: dict[str, Any] = self.decoder.counters()
        link["reconnects"] = self.reconnects
        link["stale_events"] = self.stale_events
        link["layout_errors"] = self.layout_errors
        link["state"] = str(self._final_state or self._state.reported)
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
    def state(self) -> LinkState:
        """Where the link is, all six states (:class:`LinkState`)."""
        return self._state

    @property
    def link_state(self) -> LinkState:
        """What the ``link`` signal says: ``"up"``, ``"stale"`` or ``"down"``."""
        return self._state.reported

    # Connecting ----------------------------------------------------------------------------

    async def _connect(self) -> Connection:
        loop = asyncio.get_running_loop()
        conn = Connection(loop)
        conn.transport = await self._open_transport(lambda: LinkProtocol(self, conn))
        # The device's seq restarts after a reset; partial bytes belong to the old stream.
        self.decoder.reset()
        # Before any byte of the new stream: its first SENSORS publishes every sensor.
        self._watch.last_sensors = -math.inf
        self._device_s = -math.inf
        for ch in self._channels:
            ch.due = -math.inf
        self._rebase_counters = True
        self._conn = conn
        return conn

    async def _open_transport(
        self, protocol_factory: Callable[[], asyncio.Protocol]
    ) -> asyncio.Transport:
        """Open the port; the firmware backend connects to an emulated board's UART instead."""
        return await open_port(self.port, self.baud, protocol_factory)

    async def _handshake(self, conn: Connection) -> None:
        timeout = self.settings.hello_timeout_s
        self.manifest = await handshake(
            conn,
            partial(self._write, conn),
            expected=self.expected,
            robot=self.config.robot,
            port=self.port,
            config=self._config_msg,
            timeout_s=timeout,
            first_within_s=max(timeout, 5 * self.report_period_s),
        )

    async def _close_conn(self, conn: Connection, *, send_stop: bool) -> None:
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

    async def _reconnect(self, old: Connection | None) -> None:
        if old is not None:
            # Closed (and its lock released) before the port is opened again.
            await self._close_conn(old, send_stop=True)
        first, longest = self.settings.reconnect_backoff_s
        if await retry(
            self._reconnect_once,
            Backoff(first, longest),
            wanted=lambda: self._state is LinkState.DOWN,
        ):
            self.reconnects += 1
            self._link_up(reconnect=True)

    async def _reconnect_once(self) -> bool:
        try:
            conn = await self._connect()
        except BackendError as exc:
            log.debug("reconnect to %s failed: %s", self.port, exc)
            return False
        self._state = LinkState.HANDSHAKE
        try:
            await self._handshake(conn)
        except BackendError as exc:
            log.debug("handshake with %s failed: %s", self.port, exc)
            self._state = LinkState.DOWN
            await self._close_conn(conn, send_stop=False)
            return False
        except BaseException:
            await self._close_conn(conn, send_stop=False)
            raise
        return True

    # Moving between states -------------------------------------------------------------------

    def _publish_link(self, state: LinkState) -> None:
        link = self._link
        value = str(state.reported)
        if link is not None and link.value != value:
            loop = self._loop
            link.publish(value, loop.time() if loop is not None else 0.0)

    def _event(self, kind: str, **data: Any) -> None:
        now = self._loop.time() if self._loop is not None else 0.0
        self._events.append(BackendEvent(now, kind, {"port": self.port, **data}))

    def _link_up(self, *, reconnect: bool) -> None:
        self._state = LinkState.UP
        self._publish_link(LinkState.UP)
        manifest = self.manifest
        firmware = None if manifest is None else _firmware(manifest)
        self._event("link_up", firmware=firmware, reconnect=reconnect)
        assert self._loop is not None
        self._watch.start(self._loop)

    def _link_down(self, reason: str, old: Connection | None = None) -> None:
        """The port is gone (or given up): stop watching, tell everyone, start reconnecting.

        ``old`` is a connection still open that the reconnect closes first.
        """
        self._watch.stop()
        self._state = LinkState.DOWN
        self._publish_link(LinkState.DOWN)
        self._event("link_down", reason=reason)
        log.warning("serial link on %s down (%s); reconnecting", self.port, reason)
        self._spawn(self._reconnect(old))

    def _go_stale(self, silent: float) -> None:
        if self._state is not LinkState.UP:
            return
        self._state = LinkState.STALE
        self.stale_events += 1
        self._publish_link(LinkState.STALE)
        self._event("link_stale", silent_s=round(silent, 4))
        log.warning("serial link on %s stale: no SENSORS for %.0f ms", self.port, silent * 1e3)
        conn = self._conn
        if conn is not None and conn.transport is not None and conn.writable():
            self._write_motor(conn.transport, _STOP, reaction=False)

    def _lost(self, silent: float) -> None:
        """Stale for too long: give the port up and reconnect, as after an unplug."""
        if self._state is not LinkState.STALE:
            return
        conn, self._conn = self._conn, None
        self._link_down(f"no SENSORS for {silent:.2f} s", old=conn)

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

    # Bytes in and out ------------------------------------------------------------------------

    def _write(self, conn: Connection, msg: Message) -> None:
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

    def _on_data(self, conn: Connection, data: bytes) -> None:
        arrival = time.perf_counter_ns() if self.instrument else 0
        if conn is not self._conn:
            return  # bytes from a port already given up
        latest: Sensors | None = None
        for frame in self.decoder.feed(data):
            msg = frame.message
            if isinstance(msg, Sensors):
                if conn.acked:
                    latest = msg
            else:
                conn.take(msg)
        # Several SENSORS in one read (after a stall) are one late reading: act on the newest.
        if latest is not None:
            self._on_sensors(conn, latest, arrival)

    def _on_sensors(self, conn: Connection, msg: Sensors, arrival: int) -> None:
        if not msg.configured:
            # The device reset since our ACK (it forgets CONFIG): ignore it until re-acked.
            conn.expect_ack()
            self._event("device_reset")
            self._spawn(
                reconfigure(
                    conn,
                    partial(self._write, conn),
                    self._config_msg,
                    current=lambda: self._conn is conn,
                )
            )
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
        self._watch.last_sensors = now
        if self._state is LinkState.STALE:
            self._state = LinkState.UP
            self._publish_link(LinkState.UP)
            self._event("link_up", firmware=None, reconnect=False, after="stale")
            self._watch.start(loop)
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
        # Publish each sensor at its own rate: due within half a report period means now
        # (a tie too: TIE_S).
        half = 0.5 * self.report_period_s + TIE_S
        for ch in self._channels:
            raw = raws[ch.index]
            if ch.counter:
                raw = rebased(ch, raw, rebase)
            if device_s + half >= ch.due:
                ch.signal.publish(ch.convert(raw), now)
                due = ch.due + ch.period_s
                ch.due = due if due > device_s else device_s + ch.period_s
        if not conn.first.done():
            conn.first.set_result(None)
        if self._state is LinkState.UP and conn.transport is not None:
            # The firmware stops the motors without MOTOR frames: if the control loop wrote
            # none since the previous SENSORS, repeat the held command (a stop once it is old).
            if not self._motor_since_sensors:
                held = self._command if now - self._command_at <= self._hold_s else _STOP
                self._write_motor(conn.transport, held, reaction=False)
            self._motor_since_sensors = False
        if arrival:
            self._arrival_ns = arrival
            self.last_arrival_ns = arrival

    def _on_lost(self, conn: Connection, exc: Exception | None) -> None:
        reason = "port closed" if exc is None else (str(exc) or type(exc).__name__)
        if not conn.lost.done():
            conn.lost.set_result(reason)
        if conn is not self._conn:
            return
        self._conn = None
        if self._state.connected:
            self._link_down(reason)

    def _unquiet(self) -> None:
        restore, self._restore_handler = self._restore_handler, None
        if restore is not None:
            restore()


def _firmware(manifest: Manifest) -> str:
    major, minor = manifest.fw_version
    return f"{shown(manifest.firmware_id)} {major}.{minor}"
