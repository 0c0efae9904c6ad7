"""The robot4 firmware, run on simavr's emulated ATmega328P, speaks wire protocol v1.

The firmware's clock is the simulator's, so every time checked here is simulated time; the
host side only waits (with a deadline) for frames to arrive. Skips when the AVR toolchain or
simavr is not installed (``firmware/install-toolchain.sh --simavr``).
"""

from __future__ import annotations

import itertools
import random
import shutil
import subprocess
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from subsume.backends.serial.protocol import (
    CAP_ENCODER,
    CAP_MOTOR_TIMEOUT,
    TYPE_CONFIG,
    Ack,
    Config,
    Frame,
    FrameDecoder,
    Hello,
    HelloRequest,
    Message,
    Motor,
    Sensors,
    encode_frame,
)

serial = pytest.importorskip("serial", reason="pyserial is not installed")

ROOT = Path(__file__).resolve().parents[2]
FIRMWARE = ROOT / "firmware"
ELF = FIRMWARE / "robot4" / "build-uno" / "robot4.elf"
SIM = FIRMWARE / "simavr" / "robot4_sim"
WAIT_S = 10.0
RETRY_S = 0.5
MILLIVOLTS = (0, 1000, 2500, 5000, 4000, 250)


def _missing_tools() -> str | None:
    if shutil.which("avr-gcc") is None or not Path("/usr/share/arduino/Arduino.mk").exists():
        return "AVR toolchain not installed (firmware/install-toolchain.sh)"
    if not Path("/usr/include/simavr/sim_avr.h").exists() or shutil.which("cc") is None:
        return "simavr not installed (firmware/install-toolchain.sh --simavr)"
    return None


@pytest.fixture(scope="module")
def built() -> None:
    reason = _missing_tools()
    if reason is not None:
        pytest.skip(reason)
    for folder in (FIRMWARE / "robot4", FIRMWARE / "simavr"):
        result = subprocess.run(
            ["make", "-C", str(folder)], capture_output=True, text=True, timeout=600, check=False
        )
        assert result.returncode == 0, f"make -C {folder} failed:\n{result.stdout}{result.stderr}"


def _sensors(frame: Frame) -> Sensors:
    assert isinstance(frame.message, Sensors)
    return frame.message


class SimulatedRobot:
    """One simavr process running the firmware, and a pyserial link to its UART."""

    def __init__(self, encoder_hz: int) -> None:
        args = [str(SIM), str(ELF), str(encoder_hz), *map(str, MILLIVOLTS)]
        self.process = subprocess.Popen(args, stdout=subprocess.PIPE, text=True)
        assert self.process.stdout is not None
        pty = ""
        for line in self.process.stdout:
            if line.startswith("PTY "):
                pty = line.split()[1]
                break
        self.motor_events: list[tuple[int, str, int]] = []
        self._reader = threading.Thread(target=self._read_events, daemon=True)
        self._reader.start()
        try:
            assert pty, "simulator exited before opening its UART"
            self.port = serial.Serial(pty, 115200, timeout=0.05)
        except BaseException:
            self._stop_process()
            raise
        self.decoder = FrameDecoder()
        self._pending: deque[Frame] = deque()
        self.seq = 0

    def _read_events(self) -> None:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            if line.startswith("MOTOR "):
                _, ms, pin, value = line.split()
                self.motor_events.append((int(ms), pin, int(value)))

    def send(self, message: Message) -> None:
        self.port.write(encode_frame(message, self.seq))
        self.seq += 1

    def wait_for(self, wanted: Callable[[Frame], bool], timeout_s: float = WAIT_S) -> Frame:
        """Read frames until one is ``wanted``; fail after ``timeout_s`` of wall time."""
        frame = self._next(wanted, timeout_s)
        if frame is None:
            raise AssertionError(f"no wanted frame within {timeout_s} s; {self.decoder.counters()}")
        return frame

    def request(self, message: Message, answered: Callable[[Frame], bool]) -> Frame:
        """Send ``message`` every RETRY_S until it is answered, as the protocol's host does.

        A request can be lost for real: bytes that reach the UART before the firmware has
        enabled it are dropped, as on the board.
        """
        deadline = time.monotonic() + WAIT_S
        while time.monotonic() < deadline:
            self.send(message)
            frame = self._next(answered, RETRY_S)
            if frame is not None:
                return frame
        raise AssertionError(f"{message} unanswered within {WAIT_S} s; {self.decoder.counters()}")

    def _next(self, wanted: Callable[[Frame], bool], timeout_s: float) -> Frame | None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            while self._pending:
                frame = self._pending.popleft()
                if wanted(frame):
                    return frame
            self._pending.extend(self.decoder.feed(self.port.read(4096)))
        return None

    def sensor_frames(self, count: int, wanted: Callable[[Sensors], bool]) -> list[Frame]:
        return [
            self.wait_for(lambda f: isinstance(f.message, Sensors) and wanted(f.message))
            for _ in range(count)
        ]

    def sensors(
        self, count: int, wanted: Callable[[Sensors], bool] = lambda _: True
    ) -> list[Sensors]:
        return [_sensors(frame) for frame in self.sensor_frames(count, wanted)]

    def handshake(self, config: Config) -> None:
        self.request(HelloRequest(), lambda f: isinstance(f.message, Hello))
        self.request(config, lambda f: f.message == Ack(TYPE_CONFIG))

    def close(self) -> None:
        self.port.close()
        self._stop_process()

    def _stop_process(self) -> None:
        self.process.terminate()
        self.process.wait(timeout=10)
        self._reader.join(timeout=10)
        assert self.process.stdout is not None
        self.process.stdout.close()


@pytest.fixture
def start_robot(built: None) -> Iterator[Callable[..., SimulatedRobot]]:
    robots: list[SimulatedRobot] = []

    def start(encoder_hz: int = 0) -> SimulatedRobot:
        robots.append(SimulatedRobot(encoder_hz))
        return robots[-1]

    yield start
    for robot in robots:
        robot.close()


EXPECTED_HELLO = Hello(1, 0, CAP_ENCODER | CAP_MOTOR_TIMEOUT, light_count=4, range_count=2)


def test_firmware_answers_a_hello_request_with_its_identity(
    start_robot: Callable[..., SimulatedRobot],
) -> None:
    robot = start_robot()
    frame = robot.request(HelloRequest(), lambda f: isinstance(f.message, Hello) and f.seq > 0)
    assert frame.message == EXPECTED_HELLO


def test_firmware_acks_config_and_streams_sensors_at_the_configured_period(
    start_robot: Callable[..., SimulatedRobot],
) -> None:
    robot = start_robot()
    robot.handshake(Config(report_period_ms=10, motor_timeout_ms=250))
    frames = robot.sensor_frames(21, lambda _: True)
    assert all(_sensors(f).configured for f in frames)
    # Only pairs with consecutive seq: a host stalled long enough can lose pty bytes.
    steps = [
        _sensors(b).device_time_ms - _sensors(a).device_time_ms
        for a, b in itertools.pairwise(frames)
        if b.seq == (a.seq + 1) & 0xFF
    ]
    # millis() on a 16 MHz Uno ticks every 1.024 ms, skipping a value now and then.
    assert steps
    assert set(steps) <= {9, 10, 11}
    assert 9.5 <= sum(steps) / len(steps) <= 10.5


def test_firmware_reports_raw_adc_counts_of_the_sensor_voltages(
    start_robot: Callable[..., SimulatedRobot],
) -> None:
    robot = start_robot()
    [reading] = robot.sensors(1)
    expected = [mv * 1023 // 5000 for mv in MILLIVOLTS]
    for got, want in zip((*reading.light, *reading.range), expected, strict=True):
        assert abs(got - want) <= 1


def test_firmware_drives_the_h_bridge_and_stops_it_when_motor_frames_stop(
    start_robot: Callable[..., SimulatedRobot],
) -> None:
    robot = start_robot()
    robot.handshake(Config(report_period_ms=10, motor_timeout_ms=250))
    robot.send(Motor.from_powers(0.5, -0.75))
    robot.sensors(1, lambda r: r.motor_active)
    [stopped] = robot.sensors(1, lambda r: r.motors_stopped_by_timeout)
    assert not stopped.motor_active
    robot.close()
    events = robot.motor_events
    on = next(ms for ms, pin, value in events if (pin, value) == ("IN1", 1))
    off = next(ms for ms, pin, value in events if (pin, value) == ("IN1", 0) and ms > on)
    driving = {"IN1": 1, "IN2": 0, "IN3": 0, "IN4": 1, "PWM_L": 128, "PWM_R": 191}
    assert _outputs_at(events, on + 2) == driving
    # analogWrite(pin, 0) stops PWM with a plain digitalWrite, which the timer's PWM output the
    # harness watches never reports; both direction pins low is what leaves a motor undriven.
    after = _outputs_at(events, off + 2)
    assert [after[pin] for pin in ("IN1", "IN2", "IN3", "IN4")] == [0, 0, 0, 0]
    assert 248 <= off - on <= 262  # millis() runs in 1.024 ms steps


def _outputs_at(events: list[tuple[int, str, int]], ms: int) -> dict[str, int]:
    """The last value of every motor output at simulated time ``ms``."""
    return {pin: value for when, pin, value in events if when <= ms}


def test_firmware_counts_encoder_ticks(start_robot: Callable[..., SimulatedRobot]) -> None:
    robot = start_robot(encoder_hz=200)
    first, *_, last = robot.sensors(20)
    ticks_per_s = (
        (last.encoder - first.encoder) * 1000 / (last.device_time_ms - first.device_time_ms)
    )
    assert 190 <= ticks_per_s <= 210


def test_firmware_resyncs_after_garbage_and_still_answers(
    start_robot: Callable[..., SimulatedRobot],
) -> None:
    robot = start_robot()
    robot.request(HelloRequest(), lambda f: isinstance(f.message, Hello) and f.seq > 0)
    robot.port.write(random.Random(3).randbytes(3000) + b"\x01" * 500 + b"\x00")
    # Nothing but a CONFIG that got through makes the firmware send an ACK.
    robot.request(Config(report_period_ms=7), lambda f: f.message == Ack(TYPE_CONFIG))
    assert all(r.configured for r in robot.sensors(3))
