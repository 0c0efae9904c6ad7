"""The serial backend against the emulated firmware (and a scripted board) over real ptys.

Everything here runs in real time on an ordinary event loop; waits are on conditions with
generous deadlines, so a slow machine makes a test slower, not red.
"""

from __future__ import annotations

import asyncio
import errno
import os
from collections.abc import Awaitable, Callable, Iterator
from pathlib import Path
from typing import Any, ClassVar

import pytest
from conftest import REPO, until

from subsume.backends.serial.backend import SerialBackend
from subsume.backends.serial.emulator import Emulator
from subsume.backends.serial.link import open_error_message
from subsume.backends.serial.manifest import ReadingsLayout, manifest_for
from subsume.backends.serial.protocol import (
    CAP_CONFIG,
    CAP_MOTOR_TIMEOUT,
    FLAG_CONFIGURED,
    TYPE_CONFIG,
    Ack,
    Config,
    FrameDecoder,
    HelloRequest,
    Message,
    Motor,
    Sensors,
    encode_frame,
)
from subsume.calibration import calibrate
from subsume.core.behaviour import Behaviour
from subsume.core.files import load_arena, load_robot
from subsume.core.registry import register
from subsume.core.runtime import make_bus
from subsume.core.session import Session
from subsume.errors import BackendError, UsageError
from subsume.schema.robot import RangefinderConfig, RobotConfig

pytest.importorskip("serial_asyncio_fast")

ROBOT4 = load_robot(REPO / "robots" / "robot4.yaml")
ARENA = load_arena(REPO / "sims" / "arena.yaml")
WAIT_S = 3.0
PERIOD_S = 0.02
MARGIN_S = 0.1


def serial_robot(**settings: Any) -> RobotConfig:
    """robot4 with a serial backend section (so behaviours may bind to ``link``)."""
    data = ROBOT4.model_dump(mode="json")
    data["backend"] = {"type": "serial", **settings}
    return RobotConfig.model_validate(data)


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


def last_motor(emu: Emulator) -> tuple[float, float] | None:
    """The last MOTOR frame the board received, as powers."""
    motors = emu.motors()
    return motors[-1][1:] if motors else None


async def stopped_last(emu: Emulator) -> None:
    """Wait until the last frame the board received is a stop (the board reads on its own
    thread, so the host's final frame may still be in the pty when close() returns)."""
    await until(lambda: last_motor(emu) == (0.0, 0.0))


def open_backend(config: RobotConfig, port: str) -> SerialBackend:
    backend = SerialBackend.from_config(config, port=port, baud=None)
    backend.attach(make_bus(config))
    return backend


async def drive(backend: SerialBackend, left: float, right: float, seconds: float) -> None:
    """Call set_motors at the control rate for a while, as the runtime would."""
    loop = asyncio.get_running_loop()
    end = loop.time() + seconds
    while loop.time() < end:
        backend.set_motors(left, right)
        await asyncio.sleep(0.05)


@pytest.mark.asyncio
async def test_the_handshake_configures_the_board_and_the_link_comes_up(
    make_emulator: Callable[..., Emulator],
) -> None:
    emu = make_emulator()
    backend = open_backend(serial_robot(report_period_ms=25, motor_timeout_ms=300), emu.port)
    assert backend.bus is not None and backend.bus["link"].value == "down"
    await backend.open()
    try:
        assert backend.link_state == "up" and backend.bus["link"].value == "up"
        assert emu.configured and emu.report_period_ms == 25 and emu.motor_timeout_ms == 300
        header = backend.header()
        assert header["port"] == emu.port and header["baud"] == 115200
        assert header["firmware"] == "robot4 2.0" and header["protocol"] == 2
        assert header["capabilities"] == CAP_MOTOR_TIMEOUT | CAP_CONFIG
        assert header["manifest_hash"] == f"{manifest_for(ROBOT4).hash:08x}"
        # open() published a first reading of every sensor.
        assert all(backend.bus[name].updates >= 1 for name in ROBOT4.sensors)
        [up] = backend.drain_events()
        assert up.kind == "link_up" and up.data["firmware"] == "robot4 2.0"
    finally:
        await backend.close()
    link = backend.summary()["link"]
    assert link["frames_ok"] >= 3 and link["state"] == "up" and link["reconnects"] == 0
    assert set(link) == {
        "frames_ok",
        "crc_errors",
        "cobs_errors",
        "length_errors",
        "unknown_types",
        "oversize",
        "resyncs",
        "seq_gaps",
        "reconnects",
        "stale_events",
        "layout_errors",
        "state",
    }
    assert link["layout_errors"] == 0
    assert backend.bus["link"].value == "down"


@register("t_link_watch")
class LinkWatch(Behaviour):
    """Never proposes; records every value of the ``link`` signal it is bound to."""

    INPUTS = ("link",)
    seen: ClassVar[list[str]] = []

    async def run(self) -> None:
        link = self.inputs.link
        LinkWatch.seen.append(link.value)
        while True:
            LinkWatch.seen.append(await link.next())


def with_link_watch(config: RobotConfig) -> RobotConfig:
    data = config.model_dump(mode="json")
    data["behaviours"].append(
        {"name": "watch", "type": "t_link_watch", "priority": 1, "inputs": {"link": "link"}}
    )
    return RobotConfig.model_validate(data)


@pytest.mark.asyncio
async def test_sensor_frames_reach_the_behaviours_of_a_runtime(
    make_emulator: Callable[..., Emulator],
) -> None:
    emu = make_emulator(seed=4)
    config = with_link_watch(serial_robot())
    assert config.reference_problems() == []
    LinkWatch.seen = []
    backend = SerialBackend.from_config(config, port=emu.port, baud=None)
    session = Session(config, backend=backend, seed=1, duration_s=1.0)
    result = await session.run()
    bus = session.runtime.bus
    # Each sensor at its own rate (light and range 20 Hz, encoder 10 Hz) from 50 Hz SENSORS;
    # the lower bounds leave room for stalls of a busy machine (frames read together count once).
    assert 12 <= bus["light"].updates <= 23
    assert 12 <= bus["range"].updates <= 23
    assert 6 <= bus["encoder"].updates <= 12
    light, ranges, ticks = bus["light"].value, bus["range"].value, bus["encoder"].value
    assert len(light) == 4 and all(0.0 <= v <= 1.0 for v in light)
    assert len(ranges) == 2 and all(0.10 <= v <= 0.80 for v in ranges)
    assert isinstance(ticks, int)
    assert result.iterations == 20 and result.wins["none"] < 20
    assert LinkWatch.seen[0] == "up"
    moving = [m for m in emu.motors() if m[1:] != (0.0, 0.0)]
    assert moving, "the behaviours never drove the robot"
    await stopped_last(emu)
    assert result.backend["link"]["frames_ok"] >= 40


@pytest.mark.asyncio
async def test_motor_frames_reach_the_board_at_once(make_emulator: Callable[..., Emulator]) -> None:
    emu = make_emulator()
    backend = open_backend(serial_robot(), emu.port)
    await backend.open()
    try:
        backend.set_motors(0.5, -0.25)
        assert backend.last_motors == (0.5, -0.25)
        await until(lambda: emu.motor == (500, -250))
        assert emu.motors()[-1][1:] == (0.5, -0.25)
        backend.set_motors(float("nan"), 7.0)  # clamped, NaN means stop
        await until(lambda: emu.motor == (0, 1000))
    finally:
        await backend.close()
    await stopped_last(emu)
    assert emu.decoder.errors == 0


@pytest.mark.asyncio
async def test_corrupted_frames_are_dropped_and_counted(
    make_emulator: Callable[..., Emulator],
) -> None:
    emu = make_emulator(corrupt_rate=0.2, drop_rate=0.05, seed=11)
    backend = open_backend(serial_robot(), emu.port)
    await backend.open()  # HELLO and ACK get through on a retry if hit
    try:
        await drive(backend, 0.4, 0.4, 1.0)
        assert backend.link_state in ("up", "stale")
    finally:
        await backend.close()
    link = backend.summary()["link"]
    bad = link["crc_errors"] + link["cobs_errors"] + link["length_errors"] + link["unknown_types"]
    assert bad > 0 and link["resyncs"] > 0 and link["seq_gaps"] > 0
    assert link["frames_ok"] > 20
    assert emu.counters["frames_corrupted"] > 0
    # Every published reading was a good one: ranges stay within the calibration's limits.
    assert backend.bus is not None
    assert all(0.10 <= v <= 0.80 for v in backend.bus["range"].value)


@pytest.mark.asyncio
async def test_a_frozen_board_makes_the_link_stale_and_commands_stop(
    make_emulator: Callable[..., Emulator],
) -> None:
    emu = make_emulator(freeze_after=0.4)
    backend = open_backend(serial_robot(report_period_ms=20), emu.port)
    assert backend.bus is not None
    link_values: list[str] = []

    async def watch() -> None:
        assert backend.bus is not None
        while True:
            link_values.append(await backend.bus["link"].next())

    await backend.open()
    watcher = asyncio.create_task(watch())
    try:
        loop = asyncio.get_running_loop()
        end = loop.time() + WAIT_S
        while backend.link_state != "stale" and loop.time() < end:
            backend.set_motors(0.5, 0.5)
            await asyncio.sleep(0.01)
        assert backend.link_state == "stale"
        await drive(backend, 0.5, 0.5, 0.3)  # the behaviours keep asking
    finally:
        watcher.cancel()
        await backend.close()
    # The freeze's stale event is the last one (a stall of this machine may add an earlier one).
    stale = [e for e in backend.drain_events() if e.kind == "link_stale"][-1]
    # Stale after 3 silent report periods: never early; late only by the event loop's
    # lateness (about a millisecond on an idle machine; the margin is for a busy one).
    stale_s = 3 * PERIOD_S
    assert stale_s - 1e-3 <= stale.data["silent_s"] <= stale_s + MARGIN_S
    assert emu.frozen_at is not None
    assert stale.time_s - emu.frozen_at <= stale_s + MARGIN_S
    assert link_values[-1] == "stale"  # what the behaviours were told, until the end
    assert backend.summary()["link"]["stale_events"] >= 1
    # What the frozen board received: the command, then from the stale mark on only stops.
    after = [m[1:] for m in emu.motors() if m[0] >= emu.frozen_at]
    first_stop = after.index((0.0, 0.0))
    assert all(m == (0.5, 0.5) for m in after[:first_stop])
    assert all(m == (0.0, 0.0) for m in after[first_stop:])
    assert len(after) - first_stop >= 5


@pytest.mark.asyncio
async def test_a_link_stale_for_long_is_closed_and_reopened(
    make_emulator: Callable[..., Emulator],
) -> None:
    emu = make_emulator(freeze_after=0.2)
    config = serial_robot(hello_timeout_s=0.3, reconnect_backoff_s=(0.05, 0.1))
    backend = open_backend(config, emu.port)
    await backend.open()
    try:
        await until(lambda: backend.link_state == "stale")
        await until(lambda: backend.link_state == "down")
        received = emu.decoder.frames_ok
        # The reconnect loop reopens the port and asks for HELLO again (a frozen board stays
        # silent, so it keeps trying); close() must end it cleanly mid-handshake.
        await until(lambda: emu.decoder.frames_ok >= received + 2)
    finally:
        await backend.close()
    events = backend.drain_events()
    [down] = [e for e in events if e.kind == "link_down"]
    stale = [e for e in events if e.kind == "link_stale"][-1]
    assert down.data["reason"].startswith("no SENSORS for")
    # Given up 1 s after the stale mark, both counted from the last SENSORS frame.
    last_sensors = stale.time_s - stale.data["silent_s"]
    given_up = 3 * PERIOD_S + 1.0
    assert given_up - 1e-3 <= down.time_s - last_sensors <= given_up + 3 * MARGIN_S
    assert backend.summary()["link"]["reconnects"] == 0
    await stopped_last(emu)


@pytest.mark.asyncio
async def test_after_an_unplug_the_host_reconnects_to_a_new_board(
    make_emulator: Callable[..., Emulator], tmp_path: Path
) -> None:
    # The host opens a symlink we control, as udev's /dev/serial/by-id/... names are.
    port = tmp_path / "robot"
    first = make_emulator(unplug_after=0.4)
    port.symlink_to(first.port)
    config = serial_robot(reconnect_backoff_s=(0.05, 0.2))
    backend = open_backend(config, str(port))
    await backend.open()
    try:
        loop = asyncio.get_running_loop()
        end = loop.time() + WAIT_S
        while backend.link_state != "down" and loop.time() < end:
            backend.set_motors(0.3, 0.3)
            await asyncio.sleep(0.02)
        assert backend.link_state == "down"
        frames_before = backend.decoder.frames_ok
        backend.set_motors(0.3, 0.3)  # no port: remembered, not written, no error
        second = make_emulator()
        fresh = tmp_path / "robot.new"
        fresh.symlink_to(second.port)
        os.replace(fresh, port)
        await until(lambda: backend.link_state == "up")
        backend.set_motors(0.2, 0.6)
        await until(lambda: second.motor == (200, 600))
        assert second.configured
        assert backend.decoder.frames_ok > frames_before  # counters carried on
    finally:
        await backend.close()
    events = backend.drain_events()
    kinds = [e.kind for e in events]
    assert kinds[0] == "link_up" and "link_down" in kinds
    [back] = [e for e in events if e.kind == "link_up" and e.data["reconnect"]]
    assert kinds.index("link_down") < events.index(back)
    assert backend.summary()["link"]["reconnects"] == 1
    await stopped_last(second)


@pytest.mark.asyncio
async def test_a_board_that_resets_is_configured_again(
    make_emulator: Callable[..., Emulator],
) -> None:
    emu = make_emulator()
    backend = open_backend(serial_robot(report_period_ms=10), emu.port)
    await backend.open()
    try:
        emu.reset()
        await until(lambda: emu.resets == 1 and emu.configured)
        assert emu.report_period_ms == 10 and emu.counters["configs"] == 2
        await until(lambda: backend.link_state == "up")
        backend.set_motors(0.1, 0.1)
        await until(lambda: emu.motor == (100, 100))
    finally:
        await backend.close()
    assert "device_reset" in [e.kind for e in backend.drain_events()]


@pytest.mark.asyncio
async def test_the_held_command_keeps_the_board_driving_then_lapses(
    make_emulator: Callable[..., Emulator],
) -> None:
    emu = make_emulator()
    backend = open_backend(serial_robot(), emu.port)
    await backend.open()
    try:
        backend.set_motors(0.4, 0.4)
        await until(lambda: emu.motor == (400, 400))
        timeouts = emu.counters["motor_timeouts"]  # the board timed out once at boot
        await asyncio.sleep(0.5)  # no set_motors for twice the firmware's timeout
        await until(lambda: emu.motor == (400, 400), timeout=0.1)
        assert emu.counters["motor_timeouts"] == timeouts
        assert sum(1 for m in emu.motors() if m[1:] == (0.4, 0.4)) >= 10
        # A control loop that stopped calling must not keep the robot driving for ever.
        await until(lambda: emu.motor == (0, 0))
        assert emu.counters["motor_timeouts"] == timeouts  # stopped by the host's stop frames
    finally:
        await backend.close()


@pytest.mark.asyncio
async def test_a_board_that_never_says_hello_is_one_clear_error_and_no_motion(
    make_emulator: Callable[..., Emulator],
) -> None:
    emu = make_emulator(freeze_after=0.0)  # silent from power-on
    config = serial_robot(hello_timeout_s=0.5)
    backend = SerialBackend.from_config(config, port=emu.port, baud=None)
    session = Session(config, backend=backend, seed=1, duration_s=5.0)
    with pytest.raises(BackendError) as info:
        await session.run()
    message = str(info.value)
    assert message == (
        f"no HELLO from {emu.port} within 0.5 s: is the firmware flashed and the baud rate right?"
    )
    assert emu.decoder.frames_ok >= 2  # the HELLO requests were sent, and repeated
    assert all(m[1:] == (0.0, 0.0) for m in emu.motors())
    assert backend.link_state == "down"


@pytest.mark.asyncio
async def test_a_missing_port_is_one_clear_sentence() -> None:
    backend = open_backend(serial_robot(), "/dev/does-not-exist-ttyACM9")
    with pytest.raises(BackendError) as info:
        await backend.open()
    assert str(info.value) == (
        "serial port /dev/does-not-exist-ttyACM9 does not exist: is the robot plugged in and"
        " the path right?"
    )
    await backend.close()
    backend.stop_motors()
    assert backend.last_motors == (0.0, 0.0)


def test_from_config_needs_a_port_and_takes_the_files_settings() -> None:
    with pytest.raises(UsageError, match="no serial port given: use --port PATH"):
        SerialBackend.from_config(ROBOT4, port=None, baud=None)
    backend = SerialBackend.from_config(
        serial_robot(port="/dev/ttyUSB7", baud=57600), port=None, baud=None
    )
    assert backend.port == "/dev/ttyUSB7" and backend.baud == 57600
    backend = SerialBackend.from_config(serial_robot(port="/dev/x"), port="/dev/y", baud=9600)
    assert backend.port == "/dev/y" and backend.baud == 9600


def test_open_errors_name_the_port_and_what_to_do() -> None:
    def err(code: int) -> OSError:
        return OSError(code, os.strerror(code))

    assert "add your user to the group" in open_error_message("/dev/ttyACM0", err(errno.EACCES))
    assert "is busy" in open_error_message("/dev/ttyACM0", err(errno.EBUSY))
    for code in (errno.EACCES, errno.EBUSY, errno.ENOENT, errno.EINVAL):
        message = open_error_message("/dev/ttyACM0", err(code))
        assert "/dev/ttyACM0" in message and "\n" not in message


def test_a_robot_whose_readings_outgrow_one_sensors_frame_is_refused_in_one_sentence() -> None:
    data = ROBOT4.model_dump(mode="json")
    for i in range(7):
        data["sensors"][f"eye{i}"] = {"kind": "light", "count": 8, "angles_deg": [0] * 8}
    with pytest.raises(BackendError, match=r"cannot run over serial protocol v2: .* needs 128"):
        SerialBackend(RobotConfig.model_validate(data), "/dev/null")


# A scripted board: the test itself plays the firmware on a pty, so readings are exact. ------


class ScriptedBoard:
    """Answers HELLO and CONFIG like the firmware; sends the SENSORS frames it is told to.

    It is the robot ``config`` (light, range, encoder sensors): its manifest is that file's.
    """

    def __init__(self, config: RobotConfig) -> None:
        self.manifest = manifest_for(config)
        self.layout = ReadingsLayout(self.manifest.sensors)
        self.master, slave = os.openpty()
        os.set_blocking(self.master, False)
        self._slave = slave
        self.port = os.ttyname(slave)
        self.decoder = FrameDecoder()
        self.received: list[Message] = []
        self.seq = 0
        asyncio.get_running_loop().add_reader(self.master, self._read)

    def _read(self) -> None:
        try:
            data = os.read(self.master, 1024)
        except OSError:
            return
        for frame in self.decoder.feed(data):
            msg = frame.message
            self.received.append(msg)
            if isinstance(msg, HelloRequest):
                for part in self.manifest.parts():
                    self.send(part)
            elif isinstance(msg, Config):
                self.send(Ack(TYPE_CONFIG))

    def send(self, msg: Message) -> None:
        os.write(self.master, encode_frame(msg, self.seq))
        self.seq += 1

    def sensors(
        self,
        light: tuple[int, int, int, int],
        ranges: tuple[int, int],
        ticks: int,
        flags: int = FLAG_CONFIGURED,
        device_ms: int | None = None,
    ) -> None:
        """Light values go to the light sensors in file order, range and ticks to the rest.

        The frame's device time is ``device_ms``, else a report period per frame sent.
        """
        values = iter(light)
        raws: list[tuple[int, ...]] = []
        for ch in self.manifest.sensors:
            if ch.kind == "light":
                raws.append(tuple(next(values) for _ in range(ch.count)))
            elif ch.kind == "rangefinder":
                raws.append(ranges)
            else:
                raws.append((ticks,))
        # The device clock moves a report period per frame, as the firmware's millis() would.
        when = 1000 + 20 * self.seq if device_ms is None else device_ms
        self.send(Sensors(when, flags, self.layout.pack(raws)))

    def close(self) -> None:
        asyncio.get_running_loop().remove_reader(self.master)
        os.close(self.master)
        os.close(self._slave)


async def feeding(board: ScriptedBoard, job: Awaitable[None]) -> None:
    """Run ``job`` (an open()) while the board streams neutral SENSORS every 20 ms."""
    task = asyncio.ensure_future(job)
    while not task.done():
        board.sensors((0, 0, 0, 0), (0, 0), 0)
        await asyncio.wait({task}, timeout=PERIOD_S)
    await task


@pytest.mark.asyncio
async def test_a_sensor_due_between_two_reports_is_published_at_the_first() -> None:
    # robot4's light is a 20 Hz sensor read from 50 Hz reports: every other due time falls
    # exactly between two reports. The first of the two is published, so that the control
    # step at the due time has it. Float rounding once sent every tie of a board up for 10 s
    # to the second, and then every other control step saw the light reading before.
    config = serial_robot()
    board = ScriptedBoard(config)
    backend = open_backend(config, board.port)
    bus = backend.bus
    assert bus is not None
    published: list[int] = []
    try:
        await feeding(board, backend.open())
        start = 10_000  # device milliseconds: 10 s after the board's reset
        for j in range(16):
            reports = backend.device_reports()[0]
            updates = bus["light"].updates
            await asyncio.sleep(PERIOD_S)
            board.sensors((j, j, j, j), (0, 0), 0, device_ms=start + 20 * j)
            await until(lambda r=reports: backend.device_reports()[0] > r)  # type: ignore[misc]
            if bus["light"].updates > updates:
                published.append(20 * j)
    finally:
        await backend.close()
        board.close()
    # Every 50 ms of the device's clock, 40 and 60 ms apart: 0 and 100 on time, 40 and 140
    # half a report period early (a tie), never 60 and 160.
    assert published == [0, 40, 100, 140, 200, 240, 300]


@pytest.mark.asyncio
async def test_each_firmware_channel_is_calibrated_into_its_robot_sensor() -> None:
    # Two light sensors of two channels each share A0..A3 in the order the file lists them.
    data = ROBOT4.model_dump(mode="json")
    data["sensors"] = {
        "left_eye": {"kind": "light", "count": 2, "angles_deg": [40, 10], "rate_hz": 50},
        "right_eye": {
            "kind": "light",
            "count": 2,
            "angles_deg": [-10, -40],
            "rate_hz": 50,
            "calibration": {"scale": 0.002, "offset": -0.1},
        },
        "range": {"kind": "rangefinder", "count": 2, "angles_deg": [20, -20], "rate_hz": 50},
        "odometer": {"kind": "wheel_encoder", "rate_hz": 50},
    }
    data["behaviours"] = [{"name": "walk", "type": "random_walk", "priority": 1}]
    config = RobotConfig.model_validate(data)
    board = ScriptedBoard(config)
    backend = open_backend(config, board.port)
    bus = backend.bus
    assert bus is not None
    try:
        await feeding(board, backend.open())
        # Each reading one report period after the last, as the firmware sends them.
        await asyncio.sleep(PERIOD_S)
        board.sensors((0, 1023, 500, 100), (300, 0), -42)
        await until(lambda: bus["odometer"].value == -42)
        assert bus["left_eye"].value == (0.0, 1.0)
        assert bus["right_eye"].value == pytest.approx((0.9, 0.1))
        rangefinder = config.sensors["range"]
        assert isinstance(rangefinder, RangefinderConfig)
        cal = rangefinder.calibration
        assert bus["range"].value == (calibrate(cal, 300), cal.max_m)
        assert bus["range"].value[0] == pytest.approx(0.2, abs=0.01)
        # Light frames before the ACK are ignored; a board that forgot CONFIG is re-configured.
        configs = sum(isinstance(m, Config) for m in board.received)
        await asyncio.sleep(PERIOD_S)
        board.sensors((9, 9, 9, 9), (9, 9), 9, flags=0)  # configured flag clear
        await until(lambda: sum(isinstance(m, Config) for m in board.received) > configs)
        assert bus["odometer"].value == -42
        await asyncio.sleep(PERIOD_S)
        board.sensors((0, 0, 0, 0), (0, 0), 7)
        await until(lambda: bus["odometer"].value == 7)
        backend.set_motors(0.25, -1.0)
        await until(lambda: Motor(250, -1000) in board.received)
    finally:
        await backend.close()
        await until(lambda: board.received[-1] == Motor(0, 0))
        board.close()
    assert board.received[-1] == Motor(0, 0)  # read before the board closed
