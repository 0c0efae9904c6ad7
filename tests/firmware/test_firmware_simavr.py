"""The generated firmware, built and run on simavr's emulated ATmega328P, speaks protocol v2.

Each robot's firmware is generated from its robot file (``subsume firmware``) and built once
per module. The firmware's clock is the simulator's, so every time checked here is simulated
time (from the harness's output log and the SENSORS frames' ``device_time_ms``); the host
side only waits, with a deadline, for frames to arrive. Inputs (voltages, switch presses,
encoder edges) are scheduled on the simulated clock, so each run is the same.

``make test`` installs the toolchain and simavr (``scripts/install-firmware-tools.sh``);
these tests skip only where that could not be done.
"""

from __future__ import annotations

import itertools
import json
import random
import shutil
import subprocess
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import pytest
from conftest import REPO

from subsume.backends.serial.manifest import (
    Manifest,
    ManifestAssembler,
    ReadingsLayout,
    compare,
    manifest_for,
)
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
from subsume.cli import main
from subsume.core.files import load_robot
from subsume.hardware.firmware import build_sketch, firmware_size, toolchain_missing, write_sketch
from subsume.schema.board import UNO, Board
from subsume.schema.robot import RobotConfig

serial = pytest.importorskip("serial", reason="pyserial is not installed")

SIM = REPO / "firmware" / "simavr" / "subsume_sim"
WAIT_S = 20.0
RETRY_S = 0.5


def _missing_tools() -> str | None:
    missing = toolchain_missing()
    if missing is not None:
        return f"{missing} (scripts/install-firmware-tools.sh)"
    if not Path("/usr/include/simavr/sim_avr.h").exists() or shutil.which("cc") is None:
        return "simavr not installed (scripts/install-firmware-tools.sh)"
    return None


def _make(folder: Path) -> None:
    result = subprocess.run(
        ["make", "-C", str(folder)], capture_output=True, text=True, timeout=600, check=False
    )
    assert result.returncode == 0, f"make -C {folder} failed:\n{result.stdout}{result.stderr}"


@pytest.fixture(scope="module")
def firmware(tmp_path_factory: pytest.TempPathFactory) -> Callable[[str], Path]:
    """``firmware(robot)``: the .elf generated from ``robots/ROBOT.yaml``, built once."""
    reason = _missing_tools()
    if reason is not None:
        pytest.skip(reason)
    _make(SIM.parent)
    built: dict[str, Path] = {}

    def build(robot: str) -> Path:
        if robot not in built:
            folder = tmp_path_factory.mktemp("sketches") / robot
            config = load_robot(REPO / "robots" / f"{robot}.yaml")
            assert config.hardware is not None
            write_sketch(config, folder)
            built[robot] = build_sketch(folder, config.hardware.board_spec)
        return built[robot]

    return build


def avr_pin(board: Board, name: str) -> str:
    """A board pin's AVR name for the harness (D4 on an Uno is PD4)."""
    port = board.pin(name).port
    assert port is not None, name
    return f"P{port[0]}{port[1]}"


class SimulatedBoard:
    """One simavr process running a robot's firmware, wired as its ``hardware:`` says, and a
    pyserial link to its UART.

    ``millivolts`` sets each analogue sensor's elements; digital inputs start released
    (HIGH), and ``presses`` pulls element ``k`` of a sensor LOW from ``start_ms`` to
    ``end_ms``; ``counter_hz`` feeds each counter a square wave, counting down where
    ``reverse`` holds its direction pin LOW. The motor outputs are logged as
    ``(simulated ms, name, value)``: ``left_dir0``, ``left_pwm``, ...
    """

    def __init__(
        self,
        elf: Path,
        robot: RobotConfig,
        *,
        millivolts: dict[str, Sequence[int]] | None = None,
        presses: Sequence[tuple[str, int, int, int]] = (),
        counter_hz: int = 0,
        reverse: bool = False,
        speed: float = 0.0,
        connect: bool = True,
    ) -> None:
        hw = robot.hardware
        assert hw is not None
        board = hw.board_spec
        args = [str(SIM), str(elf), "-x", str(speed)]
        for name, sensor in robot.sensors.items():
            pins = hw.sensors[name]
            if sensor.board_input == "analog":
                for pin, mv in zip(pins.pins, (millivolts or {}).get(name, ()), strict=False):
                    args += ["-a", f"{board.pin(pin).analog}={mv}"]
            elif sensor.board_input == "digital":
                args += [a for pin in pins.pins for a in ("-s", f"{avr_pin(board, pin)}=1")]
            elif sensor.board_input == "counter":
                for pin in pins.direction_pins or ():
                    args += ["-s", f"{avr_pin(board, pin)}={0 if reverse else 1}"]
                if counter_hz:
                    args += [
                        a
                        for pin in pins.pins
                        for a in ("-e", f"{avr_pin(board, pin)}={counter_hz}")
                    ]
        for name, element, start_ms, end_ms in presses:
            pin = avr_pin(board, hw.sensors[name].pins[element])
            args += ["-s", f"{pin}=0@{start_ms}", "-s", f"{pin}=1@{end_ms}"]
        for side in ("left", "right"):
            motor = getattr(hw.motor, side)
            for i, pin in enumerate(motor.direction_pins):
                args += ["-w", f"{side}_dir{i}={avr_pin(board, pin)}"]
            pwm = board.pin(motor.pwm_pin).pwm
            assert pwm is not None
            args += ["-t", f"{side}_pwm={pwm[2:]}"]  # OC0B -> timer 0, output B
        self.manifest = manifest_for(robot)
        self.layout = ReadingsLayout(self.manifest.sensors)
        self.process = subprocess.Popen(args, stdout=subprocess.PIPE, text=True)
        assert self.process.stdout is not None
        pty = ""
        for line in self.process.stdout:
            if line.startswith("PTY "):
                pty = line.split()[1]
                break
        self.outputs: list[tuple[int, str, int]] = []
        self._reader = threading.Thread(target=self._read_outputs, daemon=True)
        self._reader.start()
        self.pty = pty
        self.port: serial.Serial | None = None
        try:
            assert pty, "simulator exited before opening its UART"
            if connect:
                self.port = serial.Serial(pty, 115200, timeout=0.05)
        except BaseException:
            self._stop_process()
            raise
        self.decoder = FrameDecoder()
        self._pending: deque[Frame] = deque()
        self.seq = 0

    def _read_outputs(self) -> None:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            if line.startswith("OUT "):
                _, ms, name, value = line.split()
                self.outputs.append((int(ms), name, int(value)))

    def send(self, message: Message) -> None:
        assert self.port is not None
        self.port.write(encode_frame(message, self.seq))
        self.seq += 1

    def wait_for(self, wanted: Callable[[Frame], bool]) -> Frame:
        """Read frames until one is ``wanted``; fail after WAIT_S of wall time."""
        frame = self._next(wanted, WAIT_S)
        if frame is None:
            raise AssertionError(f"no wanted frame within {WAIT_S} s; {self.decoder.counters()}")
        return frame

    def request(self, message: Message, answered: Callable[[Frame], bool]) -> Frame:
        """Send ``message`` every RETRY_S until it is answered, as the host does (bytes that
        reach the UART before the firmware has enabled it are lost, as on the board)."""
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
            assert self.port is not None
            self._pending.extend(self.decoder.feed(self.port.read(4096)))
        return None

    def device_manifest(self) -> Manifest:
        """Ask with HELLO requests until every MANIFEST part of one answer has come."""
        assembler = ManifestAssembler()
        found: list[Manifest] = []

        def whole(frame: Frame) -> bool:
            if isinstance(frame.message, ManifestPart):
                manifest = assembler.add(frame.message)
                if manifest is not None:
                    found.append(manifest)
            return bool(found)

        self.request(HelloRequest(), whole)
        return found[0]

    def sensor_frames(self, count: int) -> list[Frame]:
        return [self.wait_for(lambda f: isinstance(f.message, Sensors)) for _ in range(count)]

    def readings(self, frame: Frame) -> dict[str, tuple[int, ...]]:
        """The frame's raw readings by sensor name."""
        assert isinstance(frame.message, Sensors)
        values = self.layout.unpack(frame.message.readings)
        return {ch.name: v for ch, v in zip(self.manifest.sensors, values, strict=True)}

    def handshake(self, config: Config) -> None:
        self.device_manifest()
        self.request(config, lambda f: f.message == Ack(TYPE_CONFIG))

    def close(self) -> None:
        if self.port is not None:
            self.port.close()
        self._stop_process()

    def _stop_process(self) -> None:
        self.process.terminate()
        self.process.wait(timeout=10)
        self._reader.join(timeout=10)
        assert self.process.stdout is not None
        self.process.stdout.close()


@pytest.fixture
def start(firmware: Callable[[str], Path]) -> Iterator[Callable[..., SimulatedBoard]]:
    boards: list[SimulatedBoard] = []

    def start_board(robot: str, **inputs: object) -> SimulatedBoard:
        config = load_robot(REPO / "robots" / f"{robot}.yaml")
        boards.append(SimulatedBoard(firmware(robot), config, **inputs))  # type: ignore[arg-type]
        return boards[-1]

    yield start_board
    for board in boards:
        board.close()


def _sensors(frame: Frame) -> Sensors:
    assert isinstance(frame.message, Sensors)
    return frame.message


@pytest.mark.parametrize("robot", ["robot4", "wallfollower"])
def test_the_firmware_s_hello_carries_the_robot_file_s_manifest(
    start: Callable[..., SimulatedBoard], robot: str
) -> None:
    board = start(robot)
    device = board.device_manifest()
    assert compare(board.manifest, device) == []
    assert device.encode() == board.manifest.encode()
    # Its SENSORS frames are laid out by it: the readings unpack to every sensor.
    assert set(board.readings(board.sensor_frames(1)[0])) == {
        ch.name for ch in board.manifest.sensors
    }


@pytest.mark.parametrize("robot", ["robot4", "wallfollower"])
def test_the_firmware_fits_an_uno_with_room_for_its_stack(
    firmware: Callable[[str], Path], robot: str
) -> None:
    flash, ram = firmware_size(firmware(robot), UNO)
    assert flash <= 32256  # the Uno's flash less its bootloader
    # Static RAM; the rest of the 2048 bytes is the stack (a frame being decoded, 128 bytes,
    # and the calls that handle it).
    assert ram <= 1024


def test_check_device_finds_the_firmware_agrees_with_its_robot_file_only(
    start: Callable[..., SimulatedBoard], capsys: pytest.CaptureFixture[str]
) -> None:
    board = start("wallfollower", connect=False)
    robots = REPO / "robots"
    assert main(["check", str(robots / "wallfollower.yaml"), "--device", board.pty]) == 0
    out, err = capsys.readouterr()
    assert "manifest agrees with robot 'wallfollower'" in out and err == ""
    assert main(["check", str(robots / "robot4.yaml"), "--device", board.pty]) == 2
    assert (
        "device: sensor 'light': file has 4 lights, device reports none" in capsys.readouterr().err
    )


def test_the_host_drives_the_wall_follower_through_its_own_firmware(
    start: Callable[..., SimulatedBoard], capsys: pytest.CaptureFixture[str]
) -> None:
    # Real time on both sides: the host's loop against the firmware's clock, for 2 s.
    board = start("wallfollower", connect=False, speed=1.0, millivolts={"range": (900,) * 3})
    robot = str(REPO / "robots" / "wallfollower.yaml")
    args = ["run", robot, "--backend", "serial", "--port", board.pty, "--duration", "2", "--json"]
    assert main(args) == 0
    result = json.loads(capsys.readouterr().out)
    link = result["link"]
    # Frames only: on a loaded machine the emulated chip may fall behind the wall clock, and
    # the host then goes stale now and then, as it would with a slow board.
    # On a loaded machine a frame now and then arrives damaged between simavr's UART and
    # its pty (1 in about 100 was seen) and the decoder resynchronises, as on a noisy cable;
    # a manifest disagreement would show as layout errors, which must be none.
    assert result["failures"] == {}
    assert link["frames_ok"] >= 20 and link["layout_errors"] == 0, link
    assert link["crc_errors"] + link["cobs_errors"] <= 0.05 * link["frames_ok"], link
    board.close()
    assert any(name.endswith("_pwm") and value > 0 for _, name, value in board.outputs)


def test_config_sets_the_report_period_and_the_motor_timeout(
    start: Callable[..., SimulatedBoard],
) -> None:
    board = start("robot4")
    board.handshake(Config(report_period_ms=10, motor_timeout_ms=100))
    frames = board.sensor_frames(21)
    assert all(_sensors(f).configured for f in frames)
    # Only pairs with consecutive seq: a host stalled long enough can lose pty bytes.
    steps = [
        _sensors(b).device_time_ms - _sensors(a).device_time_ms
        for a, b in itertools.pairwise(frames)
        if b.seq == (a.seq + 1) & 0xFF
    ]
    # millis() on a 16 MHz Uno ticks every 1.024 ms, skipping a value now and then.
    assert steps and set(steps) <= {9, 10, 11}
    board.send(Motor.from_powers(0.5, 0.5))
    board.wait_for(lambda f: isinstance(f.message, Sensors) and f.message.motor_active)
    board.wait_for(lambda f: isinstance(f.message, Sensors) and f.message.motors_stopped_by_timeout)
    board.close()  # and so every output logged
    on = next(ms for ms, name, value in board.outputs if (name, value) == ("left_dir0", 1))
    off = next(
        ms for ms, name, value in board.outputs if (name, value) == ("left_dir0", 0) and ms > on
    )
    assert 98 <= off - on <= 104  # the configured 100 ms, in millis()'s 1.024 ms steps


def test_the_motors_stop_within_250_ms_of_the_host_going_silent(
    start: Callable[..., SimulatedBoard],
) -> None:
    board = start("wallfollower")
    board.send(Motor.from_powers(0.5, -0.75))
    driving = board.wait_for(lambda f: isinstance(f.message, Sensors) and f.message.motor_active)
    stopped = board.wait_for(
        lambda f: isinstance(f.message, Sensors) and f.message.motors_stopped_by_timeout
    )
    assert not _sensors(stopped).motor_active and _sensors(driving).motor_active
    board.close()
    outputs = board.outputs
    on = next(ms for ms, name, value in outputs if (name, value) == ("left_dir0", 1))
    off = next(ms for ms, name, value in outputs if (name, value) == ("left_dir0", 0) and ms > on)
    # L298 wiring: left forward is IN1 HIGH, IN2 LOW; right reverse IN3 LOW, IN4 HIGH; duty
    # round(|p| x 255) on the enable pins.
    assert _outputs_at(outputs, on + 2) == {
        "left_dir0": 1,
        "left_dir1": 0,
        "right_dir0": 0,
        "right_dir1": 1,
        "left_pwm": 128,
        "right_pwm": 191,
    }
    # analogWrite(pin, 0) ends PWM with a plain digitalWrite, which the timer output the
    # harness watches never reports: all direction pins low is what leaves a motor undriven.
    after = _outputs_at(outputs, off + 2)
    assert [after[f"{s}_dir{i}"] for s in ("left", "right") for i in (0, 1)] == [0, 0, 0, 0]
    assert 248 <= off - on <= 256  # millis() runs in 1.024 ms steps


def _outputs_at(outputs: list[tuple[int, str, int]], ms: int) -> dict[str, int]:
    """The last value of every watched output at simulated time ``ms``."""
    return {name: value for when, name, value in outputs if when <= ms}


def test_a_bump_press_reaches_the_host_while_it_lasts(
    start: Callable[..., SimulatedBoard],
) -> None:
    board = start("wallfollower", presses=[("bump", 0, 300, 600)])
    seen: dict[int, tuple[int, ...]] = {}
    while not seen or max(seen) < 800:
        frame = board.sensor_frames(1)[0]
        seen[_sensors(frame).device_time_ms] = board.readings(frame)["bump"]
    # Sampled as the frame is sent: pressed in every frame of the press, in no other.
    inside = {t: bump for t, bump in seen.items() if 302 <= t <= 598}
    outside = {t: bump for t, bump in seen.items() if t <= 298 or t >= 602}
    assert len(inside) >= 5 and len(outside) >= 5, seen
    assert set(inside.values()) == {(1, 0)}
    assert set(outside.values()) == {(0, 0)}


def test_analogue_inputs_are_raw_counts_of_the_pin_voltage(
    start: Callable[..., SimulatedBoard],
) -> None:
    light_mv, range_mv = (0, 1000, 2500, 5000), (4000, 250)
    board = start("robot4", millivolts={"light": light_mv, "range": range_mv})
    readings = board.readings(board.sensor_frames(1)[0])
    for got, mv in zip(
        (*readings["light"], *readings["range"]), (*light_mv, *range_mv), strict=True
    ):
        assert abs(got - min(mv * 1024 // 5000, 1023)) <= 1


@pytest.mark.parametrize(("reverse", "sign"), [(False, 1), (True, -1)])
def test_the_encoder_counts_rising_edges_down_while_its_direction_pin_is_low(
    start: Callable[..., SimulatedBoard], reverse: bool, sign: int
) -> None:
    board = start("robot4", counter_hz=200, reverse=reverse)
    first, *_, last = board.sensor_frames(20)
    ticks = board.readings(last)["encoder"][0] - board.readings(first)["encoder"][0]
    ticks_per_s = ticks * 1000 / (_sensors(last).device_time_ms - _sensors(first).device_time_ms)
    assert 190 <= sign * ticks_per_s <= 210


def test_the_firmware_resyncs_after_garbage_and_still_answers(
    start: Callable[..., SimulatedBoard],
) -> None:
    board = start("wallfollower")
    board.device_manifest()
    assert board.port is not None
    board.port.write(random.Random(3).randbytes(3000) + b"\x01" * 500 + b"\x00")
    # Nothing but a CONFIG that got through makes the firmware send an ACK.
    board.request(Config(report_period_ms=7), lambda f: f.message == Ack(TYPE_CONFIG))
    assert all(_sensors(f).configured for f in board.sensor_frames(3))
