"""A StandardFirmata board on a pseudo-terminal, its pins driven by the simulator.

Written from the Firmata 2.x protocol document and StandardFirmata 2.5's behaviour, so that a
host can be tested without a board (no Firmata sketch is packaged for this machine). The
board is the robot file's ``hardware:`` board; its pins are wired as that section says, and a
simulated :class:`~subsume.backends.sim.world.World`, stepped to the current instant, gives
the levels on them:

* analogue sensors: each element's raw ADC count on its pin's channel;
* switches: a closed one pulls its pin LOW (pull-up input);
* encoders: each new tick is a HIGH then a LOW on the counter pin, the direction pin LOW
  while the wheel turns backwards;
* motors: PWM duty (``analogWrite``) and direction outputs become wheel powers.

What it answers, as StandardFirmata does: REPORT_VERSION (2.5) and the firmware's name and
version (``REPORT_FIRMWARE``); the capability and analog-mapping queries; SET_PIN_MODE (a
mode the pin lacks is ignored); REPORT_ANALOG (each channel's value goes out at once, then
every sampling interval); REPORT_DIGITAL (the port's inputs at once, then on every change);
SAMPLING_INTERVAL (at least 1 ms; 19 ms at boot); DIGITAL_MESSAGE, SET_DIGITAL_PIN_VALUE,
ANALOG_MESSAGE and EXTENDED_ANALOG writes; PIN_STATE_QUERY; SYSTEM_RESET. At boot every
analogue pin is in analog mode but none reports, and every other digital pin is an output at
LOW, as StandardFirmata's ``systemResetCallback`` leaves them. Digital inputs are checked on
every pass of its loop: at each sampling instant and after every message received (the real
sketch checks between every two messages it reads).

For tests: ``pins`` replaces the capability reply (a board without PWM on a pin),
``unplug_after`` closes the pty after that many seconds (the cable pulled), :meth:`freeze`
hangs the board with its port open, and ``baud`` paces what the board sends as a UART at that
speed would (a pty alone moves bytes at once). The emulator keeps the slave open itself, so
one emulator serves host after host, like a board that is not reset when its port opens.
``subsume emulate ROBOT --firmata`` runs one and prints ``port: /dev/pts/N``.
"""

from __future__ import annotations

import argparse
import math
import os
import select
import time
from collections import deque
from collections.abc import Sequence

from subsume.backends.firmata import protocol as fp
from subsume.backends.firmata.pins import MotorPlan, Wiring, standard_firmata
from subsume.backends.firmata.protocol import PinCaps, two_bytes
from subsume.backends.pty import WAKE_STOP, PtyDevice
from subsume.errors import UsageError
from subsume.schema.arena import ArenaConfig
from subsume.schema.robot import RobotConfig

__all__ = ["FIRMWARE_NAME", "FirmataEmulator", "main"]

FIRMWARE_NAME = "StandardFirmata.ino"
FIRMWARE_VERSION = (2, 5)
#: StandardFirmata's sampling interval until the host sets one, and its least.
DEFAULT_SAMPLING_MS = 19
MIN_SAMPLING_MS = 1
_KEPT_VALUES = 2000
_SYSEX_MAX = 4096
#: Bytes each channel command takes after it (the protocol document's table).
_DATA_BYTES = {
    fp.DIGITAL_MESSAGE: 2,
    fp.ANALOG_MESSAGE: 2,
    fp.REPORT_ANALOG: 1,
    fp.REPORT_DIGITAL: 1,
}
_SYSTEM_BYTES = {fp.SET_PIN_MODE: 2, fp.SET_DIGITAL_PIN_VALUE: 2, fp.REPORT_VERSION: 0}


class FirmataEmulator(PtyDevice):
    """A robot's board running StandardFirmata, serving a pty in a background thread.

    >>> with FirmataEmulator(config, arena) as emu:  # doctest: +SKIP
    ...     run_host(port=emu.port)
    """

    def __init__(
        self,
        config: RobotConfig,
        arena: ArenaConfig,
        *,
        seed: int = 0,
        physics_dt_s: float = 0.01,
        pins: Sequence[PinCaps] | None = None,
        unplug_after: float | None = None,
        firmware_name: str = FIRMWARE_NAME,
        baud: int | None = None,
    ) -> None:
        super().__init__(
            config, arena, seed=seed, physics_dt_s=physics_dt_s, unplug_after=unplug_after
        )
        self.wiring = Wiring.of(config)
        self.caps: list[PinCaps] = (
            list(pins) if pins is not None else standard_firmata(self.wiring.board)
        )
        #: Pace what the board sends to this many baud (None: as fast as the pty takes it).
        self.baud = baud
        self.firmware_name = firmware_name
        self.counters: dict[str, int] = dict.fromkeys(
            (
                "bytes_received",
                "analog_reports",
                "digital_reports",
                "pwm_writes",
                "digital_writes",
                "mode_changes",
                "modes_refused",
                "queries",
                "tx_overflow",
            ),
            0,
        )
        #: The latest values sent on each analog channel (for tests: what a client may read).
        self.analog_sent: dict[int, deque[int]] = {}
        #: ``time.monotonic()`` and (left, right) power of every change of the wheels' command.
        self.received_motors: list[tuple[float, float, float]] = []
        self._inbox = bytearray()
        # Channel -> (sensor, element) for analogue sensors; the pins of the others.
        by_pin = {c.pin: c for c in self.caps}
        self._analog: dict[int, tuple[str, int]] = {}
        for plan in self.wiring.sensors:
            if plan.board_input == "analog":
                for i, pin in enumerate(plan.pins):
                    cap = by_pin.get(pin)
                    if cap is not None and cap.channel is not None:
                        self._analog[cap.channel] = (plan.name, i)
        self._last_ticks: dict[str, tuple[int, ...]] = {}
        self._reset_state()

    # Lifecycle (start, stop and the pty: PtyDevice) ----------------------------------------

    THREAD_NAME = "firmata emulator"

    def _before_serving(self) -> None:
        self._boot()

    def freeze(self) -> None:
        """Hang: from now on read and drop what the host sends and send nothing, the port
        still open (a board whose sketch locked up)."""
        self.frozen.set()

    def unplug(self) -> None:
        """Close the pty now, as a pulled cable would (the thread ends)."""
        if self._wake_w >= 0:
            os.write(self._wake_w, b"u")

    # What tests look at ----------------------------------------------------------------------

    @property
    def wheels(self) -> tuple[float, float]:
        """The wheel powers the pins command now."""
        return self._wheels

    def pin_mode(self, pin: int) -> str | None:
        return self.modes.get(pin)

    # The sketch ------------------------------------------------------------------------------

    def _now(self) -> float:
        return time.monotonic() - self.started_at

    def _reset_state(self) -> None:
        """``systemResetCallback``: analogue pins in analog mode and reporting, every other
        digital pin an output at LOW, no digital reporting, the boot sampling interval."""
        self.modes: dict[int, str] = {}
        self.levels: dict[int, bool] = {}
        self.duty: dict[int, int] = {}
        self.analog_reported: set[int] = set()
        self.ports_reported: set[int] = set()
        self._port_sent: dict[int, int] = {}
        self.sampling_ms = DEFAULT_SAMPLING_MS
        for cap in self.caps:
            if cap.can("analog"):
                # In analog mode, but not reporting: "by default, do not report any analog
                # inputs" (the sketch clears analogInputsToReport after setting the modes).
                self.modes[cap.pin] = "analog"
            elif cap.can("output"):
                self.modes[cap.pin] = "output"
                self.levels[cap.pin] = False
        self._wheels = (0.0, 0.0)
        self._next_sample = 0.0
        self._last_ticks = {}

    def _boot(self) -> None:
        # Firmata.begin(): the protocol version, then the firmware's name and version.
        self._send(self._version())
        self._send(self._firmware())
        self._next_sample = self._now() + self.sampling_ms / 1000.0

    def _serve(self) -> None:
        while True:
            now = self._now()
            deadlines = [self._next_sample, now + 1.0]  # wakes now and then when frozen
            if self.unplug_after is not None:
                deadlines.append(self.unplug_after)
            wait = max(0.0, min(deadlines) - now)
            ready, _, _ = select.select([self._master, self._wake_r], [], [], wait)
            if self._wake_r in ready:
                if WAKE_STOP in os.read(self._wake_r, 64):
                    return
                self._unplug()
                return
            if self.unplug_after is not None and self._now() >= self.unplug_after:
                self._unplug()
                return
            if self._master in ready:
                self._receive()
            if self.frozen.is_set():
                self._inbox.clear()
                self._next_sample = math.inf
                continue
            self._loop_once()

    def _loop_once(self) -> None:
        """One pass of the sketch's ``loop()``: digital inputs, then the analogue sample when
        its interval has passed."""
        now = self._now()
        with self.lock:
            self.world.step_until(now)
            self._drive_counters()
        self._check_digital_inputs()
        if now >= self._next_sample:
            # As the sketch does (previousMillis += samplingInterval): a late pass is caught
            # up by the passes after it, so the rate holds on average.
            self._next_sample += self.sampling_ms / 1000.0
            self._send_analog(sorted(self.analog_reported))

    def _drive_counters(self) -> None:
        """New encoder ticks as edges on the counter pins, each one seen by the loop."""
        for plan in self.wiring.sensors:
            if plan.board_input != "counter":
                continue
            raw = self.world.read_raw(plan.name)
            before = self._last_ticks.get(plan.name)
            self._last_ticks[plan.name] = raw
            if before is None:
                continue
            for i, (pin, now, was) in enumerate(zip(plan.pins, raw, before, strict=True)):
                ticks = now - was
                if ticks == 0:
                    continue
                if plan.direction_pins is not None:
                    self.levels[plan.direction_pins[i]] = ticks > 0
                for _ in range(abs(ticks)):
                    for level in (True, False):
                        self.levels[pin] = level
                        self._check_digital_inputs()

    def _input_level(self, pin: int) -> bool:
        """What ``digitalRead`` gives on an input pin now."""
        for plan in self.wiring.sensors:
            if plan.board_input == "digital" and pin in plan.pins:
                closed = self.world.read_raw(plan.name)[plan.pins.index(pin)]
                return not closed
        # A counter's pin holds its last edge; a direction pin with nothing on it the pull-up.
        return self.levels.get(pin, self.modes.get(pin) == "pullup")

    def _port_value(self, port: int) -> int:
        value = 0
        for bit in range(8):
            pin = port * 8 + bit
            if self.modes.get(pin) in ("input", "pullup") and self._input_level(pin):
                value |= 1 << bit
        return value

    def _check_digital_inputs(self, force: int | None = None) -> None:
        for port in sorted(self.ports_reported):
            value = self._port_value(port)
            if port == force or self._port_sent.get(port) != value:
                self._port_sent[port] = value
                self.counters["digital_reports"] += 1
                self._send(bytes((fp.DIGITAL_MESSAGE | port, value & 0x7F, value >> 7 & 0x7F)))

    def _send_analog(self, channels: Sequence[int]) -> None:
        if not channels:
            return
        readings: dict[str, tuple[int, ...]] = {}
        out = bytearray()
        with self.lock:
            for ch in channels:
                pin = self._channel_pin(ch)
                if pin is None or self.modes.get(pin) != "analog":
                    continue
                value = 0
                wired = self._analog.get(ch)
                if wired is not None:
                    name, i = wired
                    if name not in readings:
                        readings[name] = self.world.read_raw(name)
                    value = max(0, min(1023, readings[name][i]))
                # Channels above 15 need EXTENDED_ANALOG; StandardFirmata's boards have <= 16.
                out += bytes((fp.ANALOG_MESSAGE | (ch & 0x0F),)) + two_bytes(value)
                self.analog_sent.setdefault(ch, deque(maxlen=_KEPT_VALUES)).append(value)
                self.counters["analog_reports"] += 1
        if out:
            self._send(bytes(out))

    def _channel_pin(self, channel: int) -> int | None:
        for cap in self.caps:
            if cap.channel == channel:
                return cap.pin
        return None

    # Messages from the host --------------------------------------------------------------------

    def _receive(self) -> None:
        data = self._read(4096)
        if not data:
            return
        self.counters["bytes_received"] += len(data)
        self._inbox += data
        self._parse()

    def _parse(self) -> None:
        buf = self._inbox
        while buf:
            first = buf[0]
            if first < 0x80:  # a data byte outside any message: skipped, as Firmata does
                del buf[0]
                continue
            if first == fp.START_SYSEX:
                end = buf.find(fp.END_SYSEX)
                if end < 0:
                    if len(buf) > _SYSEX_MAX:
                        del buf[:]
                    return
                body = bytes(buf[1:end])
                del buf[: end + 1]
                if body:
                    self._sysex(body[0], body[1:])
                continue
            command = first & 0xF0 if first < 0xF0 else first
            need = _DATA_BYTES.get(command, _SYSTEM_BYTES.get(command, 0))
            data = buf[1 : 1 + need]
            if any(b >= 0x80 for b in data):  # a command cut short: start over at the next
                del buf[0]
                continue
            if len(data) < need:
                return
            del buf[: 1 + need]
            self._command(first, bytes(data))

    def _command(self, first: int, data: bytes) -> None:
        command = first & 0xF0 if first < 0xF0 else first
        channel = first & 0x0F
        if command == fp.DIGITAL_MESSAGE:
            value = data[0] | data[1] << 7
            for bit in range(8):
                pin = channel * 8 + bit
                if self.modes.get(pin) == "output":
                    self.levels[pin] = bool(value >> bit & 1)
            self.counters["digital_writes"] += 1
            self._motors_changed()
        elif command == fp.ANALOG_MESSAGE:
            self._analog_write(channel, fp.from_two_bytes(data[0], data[1]))
        elif command == fp.REPORT_ANALOG:
            if data[0]:
                self.analog_reported.add(channel)
                self._send_analog([channel])
            else:
                self.analog_reported.discard(channel)
        elif command == fp.REPORT_DIGITAL:
            if data[0]:
                self.ports_reported.add(channel)
                self._check_digital_inputs(force=channel)
            else:
                self.ports_reported.discard(channel)
        elif command == fp.SET_PIN_MODE:
            self._set_mode(data[0], data[1])
        elif command == fp.SET_DIGITAL_PIN_VALUE:
            if self.modes.get(data[0]) == "output":
                self.levels[data[0]] = bool(data[1])
                self.counters["digital_writes"] += 1
                self._motors_changed()
        elif command == fp.REPORT_VERSION:
            self.counters["queries"] += 1
            self._send(self._version())
        elif command == fp.SYSTEM_RESET:
            self._reset_state()
            self._motors_changed()

    def _sysex(self, command: int, data: bytes) -> None:
        if command == fp.REPORT_FIRMWARE:
            self.counters["queries"] += 1
            self._send(self._firmware())
        elif command == fp.CAPABILITY_QUERY:
            self.counters["queries"] += 1
            self._send(fp.capability_reply(self.caps))
        elif command == fp.ANALOG_MAPPING_QUERY:
            self.counters["queries"] += 1
            self._send(fp.analog_mapping_reply(self.caps))
        elif command == fp.SAMPLING_INTERVAL and len(data) >= 2:
            self.sampling_ms = max(MIN_SAMPLING_MS, fp.from_two_bytes(data[0], data[1]))
            self._next_sample = self._now() + self.sampling_ms / 1000.0
        elif command == fp.EXTENDED_ANALOG and len(data) >= 2:
            value = 0
            for i, b in enumerate(data[1:4]):
                value |= b << (7 * i)
            self._analog_write(data[0], value)
        elif command == fp.PIN_STATE_QUERY and data:
            self._pin_state(data[0])

    def _set_mode(self, pin: int, mode: int) -> None:
        name = fp.MODE_NAMES.get(mode)
        cap = self.caps[pin] if pin < len(self.caps) else None
        if name is None or cap is None or not cap.can(name):
            # StandardFirmata sets only the modes a pin has; the rest it leaves as they were.
            self.counters["modes_refused"] += 1
            return
        self.counters["mode_changes"] += 1
        previous = self.modes.get(pin)
        self.modes[pin] = name
        if cap.channel is not None:
            # reportAnalogCallback: analog mode turns the channel's reports on (its value goes
            # out at once), any other mode off.
            if name == "analog":
                self.analog_reported.add(cap.channel)
                self._send_analog([cap.channel])
            else:
                self.analog_reported.discard(cap.channel)
        if name == "output":
            self.levels[pin] = False if previous == "pwm" else self.levels.get(pin, False)
        elif name == "pwm":
            self.duty[pin] = 0
        elif name in ("input", "pullup"):
            self.levels.pop(pin, None)
        self._motors_changed()

    def _analog_write(self, pin: int, value: int) -> None:
        if self.modes.get(pin) != "pwm":
            return
        self.duty[pin] = min(255, value)
        self.counters["pwm_writes"] += 1
        self._motors_changed()

    def _pin_state(self, pin: int) -> None:
        mode = self.modes.get(pin)
        if mode is None and pin >= len(self.caps):
            return
        state = self.duty.get(pin, 0) if mode == "pwm" else int(self.levels.get(pin, False))
        body = bytes((pin, fp.MODES.get(mode or "output", 1))) + bytes((state & 0x7F,))
        if state >> 7:
            body += bytes((state >> 7 & 0x7F,))
        self._send(bytes((fp.START_SYSEX, fp.PIN_STATE_RESPONSE)) + body + bytes((fp.END_SYSEX,)))

    def _motor_power(self, plan: MotorPlan) -> float:
        pwm = plan.pwm
        mode = self.modes.get(pwm)
        duty = (
            self.duty.get(pwm, 0)
            if mode == "pwm"
            else 255
            if mode == "output" and self.levels.get(pwm)
            else 0
        )
        levels = [
            self.modes.get(p) == "output" and self.levels.get(p, False) for p in plan.direction
        ]
        return plan.power(duty, levels)

    def _motors_changed(self) -> None:
        wheels = (self._motor_power(self.wiring.left), self._motor_power(self.wiring.right))
        if wheels == self._wheels:
            return
        with self.lock:
            # The old command drove the wheels until now; the new one from here on.
            self.world.step_until(self._now())
            self.world.set_wheels(*wheels)
        self._wheels = wheels
        self.received_motors.append((time.monotonic(), *wheels))

    # Bytes to the host ----------------------------------------------------------------------

    def _version(self) -> bytes:
        return bytes((fp.REPORT_VERSION, *fp.PROTOCOL_VERSION))

    def _firmware(self) -> bytes:
        name = b"".join(bytes((c & 0x7F, c >> 7 & 0x7F)) for c in self.firmware_name.encode())
        head = bytes((fp.START_SYSEX, fp.REPORT_FIRMWARE, *FIRMWARE_VERSION))
        return head + name + bytes((fp.END_SYSEX,))

    def _send(self, data: bytes) -> None:
        if self.baud:
            # The last byte leaves the UART this much later (8N1: 10 bits a byte); the sketch
            # waits for it, as Serial.write does once its 64-byte buffer is full.
            time.sleep(len(data) * 10 / self.baud)
        self._write(data)

    def _unplug(self) -> None:
        with self.lock:
            self.world.set_wheels(0.0, 0.0)  # the board lost power with its cable
        self._wheels = (0.0, 0.0)
        self._close_pty()
        self.unplugged.set()


def main(args: argparse.Namespace) -> int:
    """``subsume emulate ROBOT --firmata``: serve one board until SIGINT or SIGTERM."""
    from subsume.backends.serial.emulator import emulated_robot, emulator_arena
    from subsume.core.files import load_arena
    from subsume.errors import BackendError

    config_path, config = emulated_robot(args)
    if config.hardware is None:
        raise UsageError(
            f"{config_path} has no hardware: section, so there is no board to emulate:"
            " add one (docs/hardware.md)"
        )
    arena = load_arena(emulator_arena(config, config_path, getattr(args, "arena", None)))
    try:
        emulator = FirmataEmulator(
            config,
            arena,
            seed=getattr(args, "seed", 0) or 0,
            unplug_after=getattr(args, "unplug_after", None),
            baud=getattr(args, "baud", None),
        )
    except BackendError as exc:
        raise UsageError(str(exc)) from None
    return emulator.serve_in_foreground(
        lambda s: (
            f"sent {s['analog_reports']} analog and {s['digital_reports']} digital"
            f" reports, received {s['pwm_writes']} PWM and {s['digital_writes']} digital writes,"
            f" lamps reached {s['lamps_reached']}"
        )
    )
