"""Emulated firmware for any robot file on a pseudo-terminal, to test the serial backend
without a board.

:class:`Emulator` opens a pty pair with :func:`os.openpty`; the host opens the slave's path
(:attr:`Emulator.port`, e.g. ``/dev/pts/3``) with pyserial exactly as it would open
``/dev/ttyACM0``, and a background thread serves the master side, doing in real time what
the generated firmware's ``loop()`` does (``subsume/hardware/sketch/firmware.ino``):

* the robot file's manifest (:func:`~subsume.backends.serial.manifest.manifest_for`) at
  boot and in answer to every HELLO request;
* CONFIG is applied and answered with ACK, and the report cadence restarts at the ACK;
* SENSORS every report period (20 ms until configured) read from a simulated
  :class:`~subsume.backends.sim.world.World` stepped to the current instant: each sensor's
  raw reading as its kind's simulator model gives it, packed as the manifest says, and
  ``millis()``;
* MOTOR frames drive the world's wheels with the firmware's PWM quantisation
  (``round(|v| * 255 / 1000)`` of 255), and when no valid MOTOR frame came for the motor
  timeout the wheels stop and the ``motors_stopped_by_timeout`` flag is set.

Faults for tests: ``corrupt_rate`` (flip a random byte of an outgoing frame), ``drop_rate``
(lose a whole outgoing frame; its ``seq`` is spent, as on a noisy line), ``freeze_after``
(stop answering and sending, keep the port open: a hung board) and ``unplug_after`` (close the
pty: the port vanishes, as when the USB cable is pulled).

The emulator keeps the slave open itself, so the master never sees a hang-up between hosts:
one emulator serves any number of connections one after another, like a board whose USB
serial chip does not reset it.

``subsume emulate`` runs one in the foreground and prints ``port: /dev/pts/N`` first.
"""

from __future__ import annotations

import argparse
import math
import os
import random
import select
import time
from pathlib import Path
from typing import Any

from subsume.backends.pty import WAKE_STOP, PtyDevice
from subsume.backends.serial.manifest import Manifest, ReadingsLayout, manifest_for
from subsume.backends.serial.protocol import (
    CAP_CONFIG,
    CAP_MOTOR_TIMEOUT,
    DEFAULT_MOTOR_TIMEOUT_MS,
    DEFAULT_REPORT_PERIOD_MS,
    FLAG_CONFIGURED,
    FLAG_MOTOR_ACTIVE,
    FLAG_MOTOR_TIMEOUT,
    MOTOR_SCALE,
    PROTOCOL_VERSION,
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
from subsume.errors import UsageError
from subsume.schema.arena import ArenaConfig
from subsume.schema.robot import RobotConfig
from subsume.text import plural

__all__ = ["DEFAULT_ARENA", "Emulator", "MotorRecord", "main"]

DEFAULT_ARENA = Path("sims/arena.yaml")
MIN_REPORT_PERIOD_MS = 5
FIRMWARE_VERSION = (PROTOCOL_VERSION, 0)
"""The firmware version the emulator's manifest reports unless told another."""
CAPABILITIES = CAP_MOTOR_TIMEOUT | CAP_CONFIG
"""The manifest capabilities the emulator reports unless told others."""
_WAKE_RESET = b"r"
#: Past a deadline by this much before acting, so ``millis()`` has surely reached it.
_WAKE_SLACK_S = 0.0002

MotorRecord = tuple[float, float, float]
"""A received MOTOR frame: (``time.monotonic()`` seconds, left power, right power)."""


def duty_power(value: int) -> float:
    """The power a wire value really drives: clamped, then PWM duty ``round(|v| * 255 / 1000)``."""
    value = max(-MOTOR_SCALE, min(MOTOR_SCALE, value))
    duty = (abs(value) * 255 + MOTOR_SCALE // 2) // MOTOR_SCALE
    return math.copysign(duty / 255.0, value) if value else 0.0


class Emulator(PtyDevice):
    """A robot's firmware serving a pty in a background thread, in real time.

    ``config`` is the robot the *device* is (its manifest, its simulated sensors): give it a
    different robot file than the host's to emulate a board that does not match.

    >>> with Emulator(config, arena) as emu:  # doctest: +SKIP
    ...     run_host(port=emu.port)
    ...     emu.motors()[-1]
    (12.5, 0.0, 0.0)
    """

    def __init__(
        self,
        config: RobotConfig,
        arena: ArenaConfig,
        *,
        seed: int = 0,
        corrupt_rate: float = 0.0,
        drop_rate: float = 0.0,
        freeze_after: float | None = None,
        unplug_after: float | None = None,
        physics_dt_s: float = 0.01,
        firmware: tuple[int, int] = FIRMWARE_VERSION,
        capabilities: int = CAPABILITIES,
    ) -> None:
        for name, rate in (("corrupt_rate", corrupt_rate), ("drop_rate", drop_rate)):
            if not 0.0 <= rate <= 1.0:
                raise ValueError(f"{name} must be within [0, 1], not {rate}")
        super().__init__(
            config, arena, seed=seed, physics_dt_s=physics_dt_s, unplug_after=unplug_after
        )
        self.corrupt_rate = corrupt_rate
        self.drop_rate = drop_rate
        self.freeze_after = freeze_after
        self.firmware = firmware
        self.capabilities = capabilities
        self.decoder = FrameDecoder()
        #: The manifest the emulator reports, and how its SENSORS are packed.
        own = manifest_for(config, motor_timeout_ms=DEFAULT_MOTOR_TIMEOUT_MS)
        self.manifest = Manifest(
            own.firmware_id,
            own.sensors,
            fw_version=firmware,
            capabilities=capabilities,
            motor_timeout_ms=DEFAULT_MOTOR_TIMEOUT_MS,
        )
        self._layout = ReadingsLayout(self.manifest.sensors)
        self._faults = random.Random(seed)
        #: Every MOTOR frame received, frozen or not, as (monotonic time, left, right) powers.
        self.received_motors: list[MotorRecord] = []
        self.counters: dict[str, int] = dict.fromkeys(
            (
                "frames_sent",
                "sensors_sent",
                "hellos_sent",
                "acks_sent",
                "frames_dropped",
                "frames_corrupted",
                "tx_overflow",
                "hello_requests",
                "configs",
                "motor_frames",
                "motor_timeouts",
            ),
            0,
        )
        # Firmware state, named as in the firmware (subsume/hardware/sketch/firmware.ino).
        self.report_period_ms = DEFAULT_REPORT_PERIOD_MS
        self.motor_timeout_ms = DEFAULT_MOTOR_TIMEOUT_MS
        self.configured = False
        self.motor_timed_out = False
        self.motor_active = False
        #: The wire values last applied to the motors.
        self.motor = (0, 0)
        #: ``millis()`` of the last valid MOTOR frame and of the last report, as in the firmware.
        self.last_motor_ms = 0
        self.last_report_ms = 0
        #: ``millis()`` when the motor timeout last stopped the motors (None: never).
        self.motor_timeout_at_ms: int | None = None
        self._tx_seq = 0
        self.resets = 0
        self.frozen_at: float | None = None
        self.unplugged_at: float | None = None

    # Lifecycle -------------------------------------------------------------------------------

    def reset(self) -> None:
        """Reboot the emulated board (as its reset button would): CONFIG is forgotten, ``seq``
        restarts at 0 and a boot HELLO goes out. The pty stays open."""
        if self._wake_w >= 0:
            os.write(self._wake_w, _WAKE_RESET)

    # What tests look at ----------------------------------------------------------------------

    def motors(self) -> list[MotorRecord]:
        """A snapshot of :attr:`received_motors`."""
        return list(self.received_motors)

    def millis(self) -> int:
        """The emulated board's ``millis()``: whole milliseconds since start."""
        return int((time.monotonic() - self.started_at) * 1000.0)

    def summary(self) -> dict[str, Any]:
        rx = {f"rx_{k}": v for k, v in self.decoder.counters().items()}
        return {**super().summary(), **rx}

    # The firmware ----------------------------------------------------------------------------

    def _serve(self) -> None:
        if self.freeze_after is not None and self.freeze_after <= 0:
            # Frozen from power-on: not even the boot HELLO (a board without firmware).
            self.frozen_at = time.monotonic()
            self.frozen.set()
        else:
            self._boot()
        while True:
            deadline = self._next_deadline()
            wait = None if deadline == math.inf else max(0.0, deadline - time.monotonic())
            ready, _, _ = select.select([self._master, self._wake_r], [], [], wait)
            if self._wake_r in ready:
                if WAKE_STOP in os.read(self._wake_r, 64):
                    return
                self._reboot()
            if self._master in ready:
                self._receive()
            self._loop_once()
            if self.unplugged.is_set():
                return

    def _boot(self) -> None:
        # setup(): motors off, HELLO unprompted, both clocks start now.
        self._send_hello()
        now = self.millis()
        self.last_motor_ms = now
        self.last_report_ms = now

    def _reboot(self) -> None:
        self.resets += 1
        self._set_motors(0, 0, self.millis())
        self.report_period_ms = DEFAULT_REPORT_PERIOD_MS
        self.motor_timeout_ms = DEFAULT_MOTOR_TIMEOUT_MS
        self.configured = False
        self.motor_timed_out = False
        self._tx_seq = 0
        self.decoder.reset()
        self._boot()

    def _next_deadline(self) -> float:
        t0 = self.started_at
        deadlines = [math.inf]
        if self.unplug_after is not None:
            deadlines.append(t0 + self.unplug_after)
        if not self.frozen.is_set():
            if self.freeze_after is not None:
                deadlines.append(t0 + self.freeze_after)
            deadlines.append(t0 + (self.last_report_ms + self.report_period_ms) / 1000.0)
            if not self.motor_timed_out:
                deadlines.append(t0 + (self.last_motor_ms + self.motor_timeout_ms) / 1000.0)
        return min(deadlines) + _WAKE_SLACK_S

    def _loop_once(self) -> None:
        """The body of the firmware's ``loop()`` after reading: timeout check, then report."""
        elapsed = time.monotonic() - self.started_at
        if self.unplug_after is not None and elapsed >= self.unplug_after:
            self._unplug()
            return
        if self.frozen.is_set():
            return
        if self.freeze_after is not None and elapsed >= self.freeze_after:
            self.frozen_at = time.monotonic()
            self.frozen.set()
            return
        now = self.millis()
        if not self.motor_timed_out and now - self.last_motor_ms >= self.motor_timeout_ms:
            self._set_motors(0, 0, now)
            self.motor_timed_out = True
            self.motor_timeout_at_ms = now
            self.counters["motor_timeouts"] += 1
        if now - self.last_report_ms >= self.report_period_ms:
            # Keep the cadence, but after a long stall start afresh rather than send a burst.
            self.last_report_ms += self.report_period_ms
            if now - self.last_report_ms >= self.report_period_ms:
                self.last_report_ms = now
            self._send(self._sensors(now))

    def _receive(self) -> None:
        for frame in self.decoder.feed(self._read(1024)):
            msg = frame.message
            if isinstance(msg, Motor):
                self.received_motors.append((time.monotonic(), *msg.powers()))
            if self.frozen.is_set():
                continue  # a hung board answers nothing
            self._handle(msg)

    def _handle(self, msg: Message) -> None:
        # Only what the firmware acts on; other valid frames it drops (length or type errors).
        if isinstance(msg, HelloRequest):
            self.counters["hello_requests"] += 1
            self._send_hello()
        elif isinstance(msg, Config):
            self.counters["configs"] += 1
            period = msg.report_period_ms
            self.report_period_ms = max(period, MIN_REPORT_PERIOD_MS)
            self.motor_timeout_ms = msg.motor_timeout_ms or DEFAULT_MOTOR_TIMEOUT_MS
            self.configured = True
            self._send(Ack(TYPE_CONFIG))
            self.last_report_ms = self.millis()  # the new cadence starts at the ACK
        elif isinstance(msg, Motor):
            self.counters["motor_frames"] += 1
            now = self.millis()
            self._set_motors(msg.left, msg.right, now)
            self.last_motor_ms = now
            self.motor_timed_out = False

    def _set_motors(self, left: int, right: int, now_ms: int) -> None:
        with self.lock:
            # The old command drove the wheels until now; the new one from here on.
            self.world.step_until(now_ms / 1000.0)
            self.world.set_wheels(duty_power(left), duty_power(right))
        self.motor = (left, right)
        self.motor_active = left != 0 or right != 0

    def _send_hello(self) -> None:
        self.counters["hellos_sent"] += 1
        for part in self.manifest.parts():
            self._send(part)

    def _flags(self) -> int:
        flags = 0
        if self.motor_timed_out:
            flags |= FLAG_MOTOR_TIMEOUT
        if self.configured:
            flags |= FLAG_CONFIGURED
        if self.motor_active:
            flags |= FLAG_MOTOR_ACTIVE
        return flags

    def _sensors(self, now_ms: int) -> Sensors:
        with self.lock:
            world = self.world
            world.step_until(now_ms / 1000.0)
            raws = [world.read_raw(ch.name) for ch in self.manifest.sensors]
        return Sensors(now_ms & 0xFFFFFFFF, self._flags(), self._layout.pack(raws))

    def _send(self, msg: Message) -> None:
        frame = bytearray(encode_frame(msg, self._tx_seq))
        self._tx_seq = (self._tx_seq + 1) & 0xFF
        counters = self.counters
        counters["frames_sent"] += 1
        if isinstance(msg, Sensors):
            counters["sensors_sent"] += 1
        elif isinstance(msg, Ack):
            counters["acks_sent"] += 1
        faults = self._faults
        if self.drop_rate and faults.random() < self.drop_rate:
            counters["frames_dropped"] += 1
            return
        if self.corrupt_rate and faults.random() < self.corrupt_rate:
            frame[faults.randrange(len(frame))] ^= faults.randrange(1, 256)
            counters["frames_corrupted"] += 1
        self._write(frame)

    def _unplug(self) -> None:
        self.unplugged_at = time.monotonic()
        self._close_pty()
        self.unplugged.set()


def emulator_arena(config: RobotConfig, robot_file: Path, given: Path | None) -> Path:
    """The arena an emulated robot lives in: ``--arena``, else the robot file's own.

    The robot file's arena is relative to the robot file, so this works from any directory.
    """
    from subsume.backends.base import RunContext
    from subsume.backends.sim.config import SimBackendConfig

    if given is not None:
        return given
    backend = config.backend
    if isinstance(backend, SimBackendConfig) and backend.arena:
        return backend.arena_path(RunContext(robot_file=robot_file))
    raise UsageError(
        f"{robot_file} names no arena for the emulated robot to live in: give --arena FILE"
    )


def emulated_robot(args: argparse.Namespace) -> tuple[Path, RobotConfig]:
    """``subsume emulate``'s robot file, ROBOT (by default ``robots/robot4.yaml``), loaded."""
    from subsume.core.files import load_robot

    given = getattr(args, "config", None)
    path = Path(given or "robots/robot4.yaml")
    if given is None and not path.exists():
        raise UsageError(f"no robot file given and there is no {path} here: give ROBOT")
    return path, load_robot(path)


def main(args: argparse.Namespace) -> int:
    """``subsume emulate``: serve one emulator until SIGINT or SIGTERM (or the unplug)."""
    from subsume.core.files import load_arena

    config_path, config = emulated_robot(args)
    arena = load_arena(emulator_arena(config, config_path, getattr(args, "arena", None)))
    emulator = Emulator(
        config,
        arena,
        seed=getattr(args, "seed", 0) or 0,
        corrupt_rate=getattr(args, "corrupt_rate", 0.0) or 0.0,
        drop_rate=getattr(args, "drop_rate", 0.0) or 0.0,
        freeze_after=getattr(args, "freeze_after", None),
        unplug_after=getattr(args, "unplug_after", None),
    )
    return emulator.serve_in_foreground(
        lambda s: (
            f"sent {plural(s['frames_sent'], 'frame')} ({s['sensors_sent']} SENSORS,"
            f" {s['frames_dropped']} dropped, {s['frames_corrupted']} corrupted), received"
            f" {plural(s['rx_frames_ok'], 'good frame')} ({s['motor_frames']} MOTOR,"
            f" {s['rx_crc_errors'] + s['rx_cobs_errors'] + s['rx_length_errors']} bad),"
            f" motor timeouts {s['motor_timeouts']}, lamps reached {s['lamps_reached']}"
        )
    )
