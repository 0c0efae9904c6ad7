"""``run --backend gpio --mock-pins``: the robot's gpiozero devices on gpiozero's own mock
pins, whose far side is the simulator, all in the simulator's virtual time.

gpiozero's :class:`~gpiozero.pins.mock.MockFactory` gives the pins; what the simulator puts
on them is what the parts would:

- motors: each wheel's power is read back from the motor pins gpiozero drives (the PWM duty
  of ``MockPWMPin``, signed by the direction pin);
- switches: a closed one pulls its pin low (the pull-up's way), an open one lets it go;
- line sensors: the pin is high over a dark line (reflectance below half);
- encoders: each new tick is one quadrature cycle on the A and B pins (four edges);
- HC-SR04: a :class:`~gpiozero.pins.mock.MockTriggerPin` that, when gpiozero pulses the
  trigger, raises the echo pin for the simulated echo's length, stamped in virtual time;
- MCP3xxx: a :class:`~gpiozero.pins.mock.MockSPIDevice` that answers gpiozero's SPI reads
  with the simulated ADC counts, bit by bit, as the chip's datasheet has it.

The pins' timestamps come from the loop's clock (the factory's ``ticks``), so a run is
deterministic for a seed.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, ClassVar

from gpiozero.pins.mock import (  # type: ignore[import-untyped]
    MockFactory,
    MockPin,
    MockPWMPin,
    MockSPIDevice,
    MockTriggerPin,
    PinState,
)

from subsume.backends.base import BackendEvent, LivePose, SteppedBackend
from subsume.backends.gpio.config import (
    BOARDS,
    AdcInput,
    ButtonInput,
    DistanceSensorInput,
    GpioBackendConfig,
    HBridgeMotorPins,
    LineSensorInput,
    RotaryEncoderInput,
)
from subsume.backends.gpio.devices import RobotDevices, device_errors
from subsume.backends.sim.world import World
from subsume.errors import BackendError
from subsume.schema.sensor import ADC_MAX

if TYPE_CHECKING:
    from subsume.missions.base import Mission
    from subsume.schema.arena import ArenaConfig
    from subsume.schema.backend import RunContext
    from subsume.schema.robot import RobotConfig

__all__ = ["MockPinsBackend", "SimAdc", "SimPinFactory", "mock_pins_backend"]

#: The HC-SR04 raises its echo about this long after the trigger pulse ends.
_ECHO_DELAY_S = 50e-6
#: MockPin keeps every state change for tests to assert on; a run keeps the latest few.
_KEEP_STATES = 64


class _VirtualTime:
    """Pin state changes stamped with the factory's clock (the loop's), not the wall's."""

    _state: Any
    _last_change: float
    states: list[Any]
    _at: float | None = None

    def _change_state(self, value: Any) -> bool:
        if self._state == value:
            return False
        t = self._at if self._at is not None else self.factory.ticks()  # type: ignore[attr-defined]
        self._state = value
        self.states.append(PinState(t - self._last_change, value))
        self._last_change = t
        return True

    def clear_states(self) -> None:
        self._last_change = self.factory.ticks()  # type: ignore[attr-defined]
        self.states = [PinState(0.0, self._state)]

    def drive_at(self, level: bool, ticks: float) -> None:
        """Drive this input to ``level`` at the instant ``ticks`` (within a sample)."""
        self._at = ticks
        try:
            if level:
                self.drive_high()  # type: ignore[attr-defined]
            else:
                self.drive_low()  # type: ignore[attr-defined]
        finally:
            self._at = None


class SimPin(_VirtualTime, MockPin):  # type: ignore[misc]
    """gpiozero's mock pin, in virtual time."""


class SimPWMPin(_VirtualTime, MockPWMPin):  # type: ignore[misc]
    """gpiozero's mock PWM pin, in virtual time."""


class SimTriggerPin(_VirtualTime, MockTriggerPin):  # type: ignore[misc]
    """An HC-SR04's trigger: a pulse raises the echo pin for ``echo_time`` (the simulated
    echo), at once and in virtual time, where gpiozero's own starts a wall-clock thread."""

    def _set_state(self, value: Any) -> None:
        MockPin._set_state(self, value)
        if value:
            echo = self.echo_pin
            rise = self.factory.ticks() + _ECHO_DELAY_S
            echo.drive_at(True, rise)
            echo.drive_at(False, rise + self.echo_time)


class SimPinFactory(MockFactory):  # type: ignore[misc]
    """gpiozero's mock pin factory, whose clock is the run's."""

    def __init__(self, revision: str, clock: Callable[[], float]) -> None:
        super().__init__(revision=revision, pin_class=SimPin)
        self._clock = clock

    def ticks(self) -> float:
        return self._clock()


class SimAdc(MockSPIDevice):  # type: ignore[misc]
    """An MCP3004/3008/3204/3208 on gpiozero's mock SPI pins, answering with ``counts``.

    The datasheet's exchange: after a start bit, SGL/DIFF and three channel bits (D2 D1
    D0); the chip samples for one clock, sends a null bit, then the result MSB first.
    """

    rx_buf: list[int]
    tx_buf: list[int]

    def __init__(self, *pins: int, bits: int, pin_factory: Any) -> None:
        super().__init__(*pins, pin_factory=pin_factory)
        self.bits = bits
        self.counts = [0] * 8
        self._state = "idle"
        self.reads = 0

    def on_start(self) -> None:
        super().on_start()
        self._state = "idle"

    def on_bit(self) -> None:
        state = self._state
        if state == "idle":
            if self.rx_buf[-1]:
                self._state = "mode"
                self.rx_buf = []
        elif state == "mode":
            self._state = "single" if self.rx_buf[-1] else "diff"
            self.rx_buf = []
        elif state in ("single", "diff"):
            if len(self.rx_buf) == 3:
                channel = self.rx_word()
                value = self.counts[channel]
                if state == "diff":
                    value = max(0, value - self.counts[channel ^ 1])
                # The sample clock and the null bit, then the result.
                self.tx_word(min(value, (1 << self.bits) - 1), self.bits + 2)
                self._state = "result"
                self.reads += 1
        elif not self.tx_buf:
            self._state = "idle"
            self.rx_buf = []


class MockPinsBackend(SteppedBackend):
    """The gpio backend's devices on mock pins, with the simulated arena behind them."""

    kind: ClassVar[str] = "gpio"
    virtual_time: ClassVar[bool] = True

    def __init__(
        self,
        config: RobotConfig,
        settings: GpioBackendConfig,
        arena: ArenaConfig,
        *,
        seed: int = 0,
    ) -> None:
        super().__init__()
        self.config = config
        self.settings = settings
        self.arena = arena
        self.seed = seed
        self.physics_dt_s = settings.physics_dt_s
        self.arena_file: str | None = None
        self.world: World | None = None
        self.factory: SimPinFactory | None = None
        self.devices: RobotDevices | None = None
        self.adc: SimAdc | None = None
        self._adc_reads: int | None = None
        self._channels: list[
            tuple[
                str,
                Callable[..., None],
                Callable[[], tuple[int, ...]],
                Callable[[], tuple[int, ...]],
                Callable[[tuple[int, ...]], None],
                float,
            ]
        ] = []
        self._due: list[float] = []
        self._counts: list[int] = []
        self._t0 = 0.0
        self._soonest = math.inf
        self._open = False
        self._snapshot: dict[str, Any] | None = None
        self._events: list[BackendEvent] = []
        #: Why the pins stopped answering (None while they do): the run ends with it.
        self.lost: str | None = None
        self._wheel_pins: tuple[Callable[[], float], Callable[[], float]] | None = None

    def _build_world(self) -> World:
        return World(
            self.arena,
            self.config.body,
            self.config.sensors,
            seed=self.seed,
            physics_dt_s=self.physics_dt_s,
        )

    def check(self) -> None:
        """Build the world once: a robot that does not fit the arena fails at once."""
        self._snapshot = self._build_world().snapshot()

    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        self.world = world = self._build_world()
        self._snapshot = world.snapshot()
        self.factory = factory = SimPinFactory(BOARDS[self.settings.board], loop.time)
        self._t0 = loop.time()
        try:
            self._far_side_before(factory)
            self.devices = RobotDevices(
                self.settings,
                self.config,
                factory,
                sampled=True,
                motor_pin_class=SimPWMPin,
                input_pin_class=SimPin,
            )
            self._wheel_pins = (
                self._wheel(self.settings, "left"),
                self._wheel(self.settings, "right"),
            )
            self._channels = []
            for name, cfg in self.config.sensors.items():
                drive = self._far_side(self.settings.sensors[name], factory)
                self._channels.append(
                    (
                        name,
                        self.bus[name].publish if self.bus is not None else _drop,
                        world.reader(name),
                        self.devices.readers[name],
                        drive,
                        1.0 / cfg.rate_hz,
                    )
                )
        except BaseException:
            self._release()
            raise
        self._converters = [cfg.converter(self.config.body) for cfg in self.config.sensors.values()]
        self._due = [self._t0] * len(self._channels)
        self._counts = [0] * len(self._channels)
        self._soonest = self._t0
        self._open = True
        self.advance_to(self._t0)

    # The far side of the pins: the simulated parts -----------------------------------------

    def _far_side_before(self, factory: SimPinFactory) -> None:
        """Pins whose far side must exist before gpiozero's device opens them: the ADC on
        the SPI bus and each HC-SR04's trigger."""
        from subsume.backends.gpio.pins import _SPI_PINS

        settings = self.settings
        if any(isinstance(s, AdcInput) for s in settings.sensors.values()):
            chip = settings.adc
            clock, mosi, miso, *selects = _SPI_PINS[chip.spi_port]
            self.adc = SimAdc(
                clock, mosi, miso, selects[chip.spi_device], bits=chip.bits, pin_factory=factory
            )
        for s in settings.sensors.values():
            if isinstance(s, DistanceSensorInput):
                for echo, trigger in zip(s.echo_pins, s.trigger_pins, strict=True):
                    factory.pin(
                        trigger,
                        pin_class=SimTriggerPin,
                        echo_pin=factory.pin(echo, pin_class=SimPin),
                    )

    def _far_side(self, wired: Any, factory: SimPinFactory) -> Callable[[tuple[int, ...]], None]:
        if isinstance(wired, AdcInput):
            adc = self.adc
            assert adc is not None
            full = (1 << adc.bits) - 1
            channels = wired.channels

            def analog(raw: tuple[int, ...]) -> None:
                for ch, counts in zip(channels, raw, strict=True):
                    adc.counts[ch] = counts if full == ADC_MAX else round(counts * full / ADC_MAX)

            return analog
        if isinstance(wired, ButtonInput):
            pins = [factory.pin(p) for p in wired.pins]
            closed_low = wired.pull_up

            def switches(raw: tuple[int, ...]) -> None:
                for pin, closed in zip(pins, raw, strict=True):
                    pin.drive_at(bool(closed) != closed_low, factory.ticks())

            return switches
        if isinstance(wired, LineSensorInput):
            pins = [factory.pin(p) for p in wired.pins]
            half = ADC_MAX // 2

            def floor(raw: tuple[int, ...]) -> None:
                for pin, counts in zip(pins, raw, strict=True):
                    pin.drive_at(counts < half, factory.ticks())

            return floor
        if isinstance(wired, RotaryEncoderInput):
            pairs = [(factory.pin(a), factory.pin(b)) for a, b in wired.pins]
            last: list[int | None] = [None] * len(pairs)

            def ticks(raw: tuple[int, ...]) -> None:
                now = factory.ticks()
                for i, ((a, b), count) in enumerate(zip(pairs, raw, strict=True)):
                    before = last[i]
                    last[i] = count
                    if before is None:
                        # The count the encoder starts from: gpiozero's starts at zero.
                        continue
                    # One quadrature cycle per tick, A leading B going forward.
                    first, second = (a, b) if count > before else (b, a)
                    for _ in range(abs(count - before)):
                        first.drive_at(False, now)
                        second.drive_at(False, now)
                        first.drive_at(True, now)
                        second.drive_at(True, now)

            return ticks
        assert isinstance(wired, DistanceSensorInput)
        triggers = [factory.pin(t, pin_class=SimTriggerPin) for t in wired.trigger_pins]

        def echoes(raw: tuple[int, ...]) -> None:
            for trigger, us in zip(triggers, raw, strict=True):
                trigger.echo_time = us * 1e-6

        return echoes

    def _wheel(self, settings: GpioBackendConfig, side: str) -> Callable[[], float]:
        """The power a wheel's driver gives its motor, from the states of its pins."""
        assert settings.motors is not None and self.factory is not None
        m = getattr(settings.motors, side)
        pin = self.factory.pin
        sign = -1.0 if m.reversed else 1.0
        if isinstance(m, HBridgeMotorPins):
            forward, backward = (
                pin(m.forward, pin_class=SimPWMPin),
                pin(m.backward, pin_class=SimPWMPin),
            )
            enable = None if m.enable is None else pin(m.enable, pin_class=SimPWMPin)

            def bridge() -> float:
                on = 1.0 if enable is None else float(enable.state)
                return sign * on * (float(forward.state) - float(backward.state))

            return bridge
        phase, en = pin(m.phase, pin_class=SimPWMPin), pin(m.enable, pin_class=SimPWMPin)

        def phase_enable() -> float:
            return sign * (-1.0 if phase.state else 1.0) * float(en.state)

        return phase_enable

    # Stepping ------------------------------------------------------------------------------

    def next_event_time(self) -> float:
        return self._soonest if self._open else math.inf

    def advance_to(self, t: float) -> None:
        world = self.world
        if not self._open or world is None:
            return
        world.step_until(t - self._t0)
        limit = t + 1e-9
        soonest = math.inf
        try:
            for i, (_name, publish, read_sim, read_pins, drive, period) in enumerate(
                self._channels
            ):
                due = self._due[i]
                if due <= limit:
                    drive(read_sim())
                    publish(self._converters[i](read_pins()), t)
                    count = self._counts[i] = self._counts[i] + 1
                    due = self._due[i] = self._t0 + count * period
                if due < soonest:
                    soonest = due
        except device_errors() as exc:
            self._vanished(t, exc)
            return
        self._soonest = soonest
        self._trim_states()

    def _trim_states(self) -> None:
        factory = self.factory
        if factory is None:
            return
        for pin in factory.pins.values():
            if len(pin.states) > _KEEP_STATES:
                del pin.states[:-1]

    def _vanished(self, t: float, exc: BaseException) -> None:
        """The pins stopped answering: motors off, and the run ends with the reason."""
        if self.lost is None:
            self.lost = f"the GPIO device stopped answering ({type(exc).__name__}: {exc})"
            self._events.append(BackendEvent(t, "gpio_lost", {"reason": self.lost}))
        self._soonest = math.inf
        self._open = False
        if self.world is not None:
            self.world.set_wheels(0.0, 0.0)
        if self.devices is not None:
            self.devices.stop_motors()

    def set_motors(self, left: float, right: float) -> None:
        if self.lost is not None:
            raise BackendError(f"{self.lost}: the motors are stopped")
        devices, world, wheels = self.devices, self.world, self._wheel_pins
        if devices is None or world is None or wheels is None:
            return
        try:
            devices.set_motors(left, right)
            world.set_wheels(wheels[0](), wheels[1]())
        except device_errors() as exc:
            self._vanished(asyncio.get_running_loop().time(), exc)
            raise BackendError(f"{self.lost}: the motors are stopped") from None
        self.last_motors = (left, right)

    def stop_motors(self) -> None:
        self.last_motors = (0.0, 0.0)
        if self.devices is not None:
            self.devices.stop_motors()
        world, wheels = self.world, self._wheel_pins
        if world is None:
            return
        # The wheels do what the pins say, as on the robot: stopped only if the pins are.
        try:
            if wheels is not None and self.devices is not None:
                world.set_wheels(wheels[0](), wheels[1]())
                return
        except Exception:  # pins gone with their factory: nothing drives the wheels
            pass
        world.set_wheels(0.0, 0.0)

    async def close(self) -> None:
        self.stop_motors()
        self._open = False
        self._soonest = math.inf
        self._release()

    def _release(self) -> None:
        devices, self.devices = self.devices, None
        if devices is not None:
            devices.close()
        adc, self.adc = self.adc, None
        if adc is not None:
            self._adc_reads = adc.reads
            adc.close()
        factory, self.factory = self.factory, None
        if factory is not None:
            factory.reset()

    # What the run reports ------------------------------------------------------------------

    def mission(self) -> Mission | None:
        return self.arena.mission.create(self.arena, self.config)

    def drain_events(self) -> list[BackendEvent]:
        out: list[BackendEvent] = []
        world = self.world
        if world is not None and world.has_events:
            t0 = self._t0
            out = [BackendEvent(t0 + e.time_s, e.kind, e.data) for e in world.drain_events()]
        if self._events:
            out += self._events
            self._events = []
        return out

    def pose(self) -> tuple[float, float, float] | None:
        return self.world.pose if self.world is not None else None

    def live_pose(self) -> LivePose | None:
        return self.world.state if self.world is not None else None

    def summary(self) -> dict[str, Any]:
        out: dict[str, Any] = {"pins": "mock", "board": self.settings.board}
        reads = self.adc.reads if self.adc is not None else self._adc_reads
        if reads is not None:
            out["adc_reads"] = reads
        if self.lost is not None:
            out["lost"] = self.lost
        if self.world is not None:
            out["distance_m"] = round(self.world.travel_m, 4)
            out["arena"] = self.arena.name
        return out

    def header(self) -> dict[str, Any]:
        snapshot = self._snapshot or self._build_world().snapshot()
        out = {
            "type": self.kind,
            "pins": "mock",
            "board": self.settings.board,
            "physics_dt_s": self.physics_dt_s,
            "arena": snapshot,
        }
        if self.arena_file is not None:
            out["arena_file"] = self.arena_file
        return out


def _drop(value: Any, t: float) -> None:
    """Where a reading goes before the backend is attached to a bus: nowhere."""


def mock_pins_backend(
    settings: GpioBackendConfig, robot: RobotConfig, context: RunContext
) -> MockPinsBackend:
    """The mock-pins backend for one run, its arena found as the sim backend finds one."""
    from subsume.backends.sim.config import SimBackendConfig, sim_settings
    from subsume.core.files import validate_arena
    from subsume.errors import ConfigError
    from subsume.schema.loader import read_document

    arena = settings.arena if settings.arena is not None else sim_settings(robot).arena
    arena_path = SimBackendConfig(arena=arena).arena_path(context)
    arena_doc = read_document(arena_path)
    backend = MockPinsBackend(robot, settings, validate_arena(arena_doc), seed=context.seed)
    backend.arena_file = str(arena_path)
    try:
        backend.check()
    except ValueError as exc:
        raise ConfigError([arena_doc.problem(("start",), str(exc))]) from None
    return backend
