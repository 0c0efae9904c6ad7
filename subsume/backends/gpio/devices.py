"""The robot's gpiozero devices on one pin factory: two motors, and a reader per sensor that
gives the sensor's raw reading (ADC counts, switch states, ticks, echo microseconds), as the
simulator and the serial link give it, so that each kind's own converter applies.

The same code reads a real Pi and gpiozero's mock pins. The two differ in one place: the
smoothed devices (``DistanceSensor``, ``LineSensor``) sample in a background thread on the
wall clock; on mock pins (``sampled=True``) that thread is stopped and each reading takes
one sample at the simulator's instant, as the thread's own loop would, so a run stays
deterministic.
"""

from __future__ import annotations

import contextlib
import math
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any

from subsume.backends.gpio.config import (
    AdcInput,
    ButtonInput,
    DistanceSensorInput,
    GpioBackendConfig,
    HBridgeMotorPins,
    LineSensorInput,
    RotaryEncoderInput,
)
from subsume.schema.sensor import ADC_MAX

if TYPE_CHECKING:
    from subsume.schema.robot import RobotConfig
    from subsume.schema.sensor import SensorConfig

__all__ = ["Reader", "RobotDevices", "device_errors", "quiet"]

Reader = Callable[[], tuple[int, ...]]


def device_errors() -> tuple[type[BaseException], ...]:
    """What a device that went away raises: gpiozero's errors and the OS's."""
    from gpiozero import GPIOZeroError  # type: ignore[import-untyped]

    return (GPIOZeroError, OSError)


@contextmanager
def quiet() -> Iterator[None]:
    """gpiozero warns that software PWM and software SPI are less precise than pigpio's:
    true, and said in docs/hardware.md; not worth a line at every start."""
    from gpiozero.exc import (  # type: ignore[import-untyped]
        PinFactoryFallback,
        PWMSoftwareFallback,
        SPISoftwareFallback,
    )

    with warnings.catch_warnings():
        for category in (PWMSoftwareFallback, SPISoftwareFallback, PinFactoryFallback):
            warnings.simplefilter("ignore", category)
        yield


class RobotDevices:
    """The gpiozero devices of one robot on ``factory``; :meth:`close` releases them all."""

    def __init__(
        self,
        cfg: GpioBackendConfig,
        robot: RobotConfig,
        factory: Any,
        *,
        sampled: bool = False,
        motor_pin_class: Any = None,
        input_pin_class: Any = None,
    ) -> None:
        self.cfg = cfg
        self.robot = robot
        self.factory = factory
        self.sampled = sampled
        self._devices: list[Any] = []
        self.readers: dict[str, Reader] = {}
        self.motors: tuple[Any, Any] | None = None
        self._signs = (1.0, 1.0)
        from gpiozero import Device

        previous = Device.pin_factory
        # gpiozero's software SPI bus is a Device built without the factory it is given (it
        # asks for the global default): name this one, for the build only.
        Device.pin_factory = factory
        try:
            with quiet():
                if motor_pin_class is not None:
                    factory.pin_class = motor_pin_class
                self.motors = self._motors()
                if input_pin_class is not None:
                    factory.pin_class = input_pin_class
                for name, sensor in robot.sensors.items():
                    self.readers[name] = self._reader(sensor, cfg.sensors[name])
        except BaseException:
            self.close()
            raise
        finally:
            Device.pin_factory = previous

    # Motors ---------------------------------------------------------------------------

    def _motors(self) -> tuple[Any, Any]:
        from gpiozero import Motor, PhaseEnableMotor

        assert self.cfg.motors is not None  # refused by pins.gpio_problems otherwise
        out = []
        signs = []
        for side in (self.cfg.motors.left, self.cfg.motors.right):
            if isinstance(side, HBridgeMotorPins):
                m = Motor(
                    side.forward,
                    side.backward,
                    enable=side.enable,
                    pwm=True,
                    pin_factory=self.factory,
                )
                pwm_devices: tuple[Any, ...] = (m.forward_device, m.backward_device)
            else:
                m = PhaseEnableMotor(side.phase, side.enable, pwm=True, pin_factory=self.factory)
                pwm_devices = (m.enable_device,)
            self._devices.append(m)
            for d in pwm_devices:
                d.frequency = self.cfg.pwm_frequency_hz
            out.append(m)
            signs.append(-1.0 if side.reversed else 1.0)
        self._signs = (signs[0], signs[1])
        return out[0], out[1]

    def set_motors(self, left: float, right: float) -> None:
        """Wheel powers in [-1, 1] onto the motor pins (PWM duty and direction)."""
        assert self.motors is not None
        a, b = self.motors
        sl, sr = self._signs
        a.value = max(-1.0, min(1.0, left * sl))
        b.value = max(-1.0, min(1.0, right * sr))

    def stop_motors(self) -> None:
        """Both motors off, each on its own: one that fails does not keep the other on."""
        for m in self.motors or ():
            with contextlib.suppress(Exception):  # best effort: stopping never raises
                m.stop()

    # Sensors ---------------------------------------------------------------------------

    def _reader(self, sensor: SensorConfig, wired: Any) -> Reader:
        f = self.factory
        if isinstance(wired, AdcInput):
            return self._adc_reader(wired)
        if isinstance(wired, ButtonInput):
            from gpiozero import Button

            buttons = [Button(p, pull_up=wired.pull_up, pin_factory=f) for p in wired.pins]
            self._devices.extend(buttons)

            def switches() -> tuple[int, ...]:
                return tuple(1 if b.is_pressed else 0 for b in buttons)

            return switches
        if isinstance(wired, RotaryEncoderInput):
            from gpiozero import RotaryEncoder

            encoders = [RotaryEncoder(a, b, max_steps=0, pin_factory=f) for a, b in wired.pins]
            self._devices.extend(encoders)

            def ticks() -> tuple[int, ...]:
                return tuple(int(e.steps) for e in encoders)

            return ticks
        if isinstance(wired, LineSensorInput):
            from gpiozero import LineSensor

            extra = {"queue_len": 1, "partial": True} if self.sampled else {}
            lines = [LineSensor(p, pin_factory=f, **extra) for p in wired.pins]
            self._devices.extend(lines)
            self._own_sampling(lines)
            sample = self._sample

            def reflectance() -> tuple[int, ...]:
                for d in lines:
                    sample(d)
                return tuple(0 if d.line_detected else ADC_MAX for d in lines)

            return reflectance
        assert isinstance(wired, DistanceSensorInput)
        return self._sonar_reader(sensor, wired)

    def _adc_reader(self, wired: AdcInput) -> Reader:
        from gpiozero import MCP3004, MCP3008, MCP3204, MCP3208

        chip = self.cfg.adc
        cls = {"MCP3004": MCP3004, "MCP3008": MCP3008, "MCP3204": MCP3204, "MCP3208": MCP3208}
        made = cls[chip.chip]
        adcs = [
            made(
                channel=ch,
                max_voltage=chip.max_voltage,
                port=chip.spi_port,
                device=chip.spi_device,
                pin_factory=self.factory,
            )
            for ch in wired.channels
        ]
        self._devices.extend(adcs)
        full = (1 << chip.bits) - 1
        if full == ADC_MAX:

            def counts() -> tuple[int, ...]:
                return tuple(int(a.raw_value) for a in adcs)

            return counts

        def scaled() -> tuple[int, ...]:
            # The sensor kinds' converters read 10-bit counts: a 12-bit chip's, scaled.
            return tuple(round(int(a.raw_value) * ADC_MAX / full) for a in adcs)

        return scaled

    def _sonar_reader(self, sensor: SensorConfig, wired: DistanceSensorInput) -> Reader:
        from gpiozero import DistanceSensor

        # The raw reading is the echo's length in microseconds: the wire format's scale is
        # metres per raw step, half the speed of sound times a microsecond.
        speed = sensor.wire().scale * 2e6
        max_m = float(getattr(sensor, "max_m", 4.0))
        extra = {"queue_len": 1, "partial": True} if self.sampled else {}
        sonars = []
        for echo, trigger in zip(wired.echo_pins, wired.trigger_pins, strict=True):
            d = DistanceSensor(echo, trigger, max_distance=max_m, pin_factory=self.factory, **extra)
            d.speed_of_sound = speed
            self._devices.append(d)
            sonars.append(d)
        self._own_sampling(sonars)
        sample = self._sample
        longest = math.ceil(2.0 * max_m / speed * 1e6)

        def echoes() -> tuple[int, ...]:
            out = []
            for d in sonars:
                sample(d)
                value = d.value
                # gpiozero says 1.0 for "at max_distance or beyond": no echo in range, which
                # the sensor kinds read as the longest echo.
                echo = longest if value >= 1.0 else round(2.0 * value * max_m / speed * 1e6)
                out.append(min(longest, echo))
            return tuple(out)

        return echoes

    def _own_sampling(self, devices: list[Any]) -> None:
        if self.sampled:
            for d in devices:
                d._queue.stop()  # gpiozero's sampler thread: on mock pins, we sample

    def _sample(self, device: Any) -> None:
        """One sample into a smoothed device's queue, as its sampler thread would take it."""
        if not self.sampled:
            return
        queue = device._queue
        with quiet():
            value = device._read()
        if value not in queue.ignore:
            queue.queue.append(value)
        if len(queue.queue) >= queue.queue.maxlen:
            queue.full.set()

    def close(self) -> None:
        """Motors off, then every device closed (pins released), newest first."""
        self.stop_motors()
        devices, self._devices = self._devices, []
        for d in reversed(devices):
            with contextlib.suppress(Exception):  # a device already gone is closed enough
                d.close()
