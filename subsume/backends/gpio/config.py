"""The Raspberry Pi backend's robot-file model: ``{type: gpio, motors: ..., sensors: ...}``.

The robot drives an H-bridge straight from the Pi's GPIO pins and reads its sensors there,
through gpiozero: ``Motor`` or ``PhaseEnableMotor`` (PWM) per wheel, and per sensor one of
``adc`` (channels of an MCP3xxx ADC on SPI), ``button`` (switches), ``line_sensor``,
``rotary_encoder`` or ``distance_sensor`` (HC-SR04). The pins are checked against the board's
pin map (gpiozero's) when a run is built and by ``subsume check --pins``: see
:mod:`subsume.backends.gpio.pins` and ``docs/hardware.md``. Nothing here imports gpiozero.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated, Any, ClassVar, Literal

from pydantic import Discriminator, Field, Tag

from subsume.backends.base import Backend, BackendConfig, RunContext
from subsume.schema.base import StrictModel

if TYPE_CHECKING:
    from subsume.schema.backend import PinRow
    from subsume.schema.robot import RobotConfig

__all__ = [
    "ADC_CHIPS",
    "BOARDS",
    "AdcChip",
    "GpioBackendConfig",
    "HBridgeMotorPins",
    "PhaseEnableMotorPins",
]

#: A pin as gpiozero names it: a BCM number (17), or "GPIO17", "BCM17", "BOARD11", "J8:11".
Pin = Annotated[int | str, Field(description="a BCM number (17) or a name: GPIO17, BOARD11")]

#: The boards whose pin maps a robot file may name, by gpiozero's revision code.
BOARDS: dict[str, str] = {
    "pi3b": "a02082",
    "pi4b": "c03112",
    "pi5": "d04170",
    "zero2w": "902120",
}
#: MCP3xxx chips read over SPI with one protocol (start, single/differential, three channel
#: bits): channels and bits of each.
ADC_CHIPS: dict[str, tuple[int, int]] = {
    "MCP3004": (4, 10),
    "MCP3008": (8, 10),
    "MCP3204": (4, 12),
    "MCP3208": (8, 12),
}


class HBridgeMotorPins(StrictModel):
    """One wheel on two H-bridge inputs (gpiozero ``Motor``): PWM on ``forward`` or
    ``backward``; ``enable``, when given, is held on (an L298N's ENA jumper wire)."""

    driver: Literal["motor"] = "motor"
    forward: Pin
    backward: Pin
    enable: Pin | None = Field(None, description="held on while the motor runs (optional)")
    reversed: bool = Field(False, description="the motor is wired the other way round")


class PhaseEnableMotorPins(StrictModel):
    """One wheel on a phase/enable driver (gpiozero ``PhaseEnableMotor``, a DRV8833 in
    phase mode or a Pololu DRV8835): ``phase`` sets the direction, ``enable`` is PWM."""

    driver: Literal["phase_enable"]
    phase: Pin
    enable: Pin
    reversed: bool = Field(False, description="the motor is wired the other way round")


def _driver(value: Any) -> str:
    if isinstance(value, dict):
        return str(value.get("driver", "motor"))
    return str(getattr(value, "driver", "motor"))


MotorPins = Annotated[
    Annotated[HBridgeMotorPins, Tag("motor")]
    | Annotated[PhaseEnableMotorPins, Tag("phase_enable")],
    Discriminator(_driver),
]


class GpioMotors(StrictModel):
    """The two powered wheels' drivers."""

    left: MotorPins
    right: MotorPins


class AdcChip(StrictModel):
    """The MCP3xxx ADC that analog sensors are read through, on the Pi's SPI bus."""

    chip: Literal["MCP3004", "MCP3008", "MCP3204", "MCP3208"] = "MCP3008"
    spi_port: Literal[0, 1] = Field(0, description="SPI0 (GPIO8-11) or SPI1 (GPIO16-21)")
    spi_device: Literal[0, 1, 2] = Field(0, description="chip select: CE0, CE1 (CE2 on SPI1)")
    max_voltage: float = Field(3.3, gt=0, le=5.5, description="the chip's reference, volts")

    @property
    def channels(self) -> int:
        return ADC_CHIPS[self.chip][0]

    @property
    def bits(self) -> int:
        return ADC_CHIPS[self.chip][1]


class AdcInput(StrictModel):
    """Analog elements (light, infrared range, reflectance) on ADC channels, in order."""

    device: Literal["adc"]
    channels: list[Annotated[int, Field(ge=0)]] = Field(min_length=1)


class ButtonInput(StrictModel):
    """Switches (a bumper's), one pin each, closed to ground with the pull-up by default."""

    device: Literal["button"]
    pins: list[Pin] = Field(min_length=1)
    pull_up: bool = Field(True, description="closed pulls the pin low (false: high)")


class LineSensorInput(StrictModel):
    """Digital line sensors (a TCRT5000 module's comparator output), one pin each: high
    over a dark line. The reading is 0 over the line, full scale beside it."""

    device: Literal["line_sensor"]
    pins: list[Pin] = Field(min_length=1)


class RotaryEncoderInput(StrictModel):
    """Quadrature encoders, an ``[a, b]`` pin pair each (gpiozero ``RotaryEncoder``)."""

    device: Literal["rotary_encoder"]
    pins: list[tuple[Pin, Pin]] = Field(min_length=1)


class DistanceSensorInput(StrictModel):
    """HC-SR04 ultrasonic sensors (gpiozero ``DistanceSensor``), an echo and a trigger pin
    each. The echo is 5 V: wire it through a divider."""

    device: Literal["distance_sensor"]
    echo_pins: list[Pin] = Field(min_length=1)
    trigger_pins: list[Pin] = Field(min_length=1)


SensorInput = Annotated[
    AdcInput | ButtonInput | LineSensorInput | RotaryEncoderInput | DistanceSensorInput,
    Field(discriminator="device"),
]


class GpioBackendConfig(BackendConfig):
    """Run on a Raspberry Pi's GPIO pins through gpiozero (``--mock-pins``: on gpiozero's
    mock pins, driven by the simulator in virtual time)."""

    type: Literal["gpio"] = "gpio"
    board: Literal["pi3b", "pi4b", "pi5", "zero2w"] = Field(
        "pi4b", description="whose pin map the pins are checked against"
    )
    pwm: Literal["software", "hardware"] = Field(
        "software",
        description=(
            "software: PWM on any GPIO pin (gpiozero's default pin drivers); hardware: only"
            " on the pins with a PWM channel (GPIO12, 13, 18, 19)"
        ),
    )
    pwm_frequency_hz: float = Field(100.0, gt=0, le=100_000, description="motor PWM frequency")
    motors: GpioMotors | None = Field(None, description="the left and right wheel drivers")
    adc: AdcChip = Field(default_factory=AdcChip, description="the ADC of adc sensors")
    sensors: dict[str, SensorInput] = Field(
        default_factory=dict, description="each sensor of the robot file and its pins"
    )
    arena: str | None = Field(None, description="arena for --mock-pins, relative to the file")
    physics_dt_s: float = Field(0.01, ge=0.0001, le=0.05, description="--mock-pins physics step")

    virtual_time: ClassVar[bool] = False
    #: ``run --mock-pins`` runs this backend on gpiozero's mock pins (subsume.cli.run).
    MOCK_PINS: ClassVar[bool] = True
    FILE_FIELDS: ClassVar[tuple[str, ...]] = ("arena",)

    def create(self, robot: RobotConfig, context: RunContext) -> Backend:
        from subsume.backends.gpio.pins import refuse_bad_pins

        refuse_bad_pins(self, robot, context)
        if context.option("mock_pins"):
            from subsume.backends.gpio.mock import mock_pins_backend

            return mock_pins_backend(self, robot, context)
        from subsume.backends.gpio.backend import GpioBackend

        return GpioBackend(robot, self)

    def pin_report(self, robot: RobotConfig, context: RunContext) -> list[PinRow]:
        from subsume.backends.gpio.pins import pin_rows

        return pin_rows(self, robot)
