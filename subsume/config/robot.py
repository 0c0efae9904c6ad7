"""Pydantic models of a robot file: body, sensors, motor, behaviours and backend.

Units are in the field names (``rate_hz``, ``radius_m``); defaults live here and nowhere else.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import (
    Field,
    SerializerFunctionWrapHandler,
    field_validator,
    model_serializer,
    model_validator,
)

from subsume.config.base import StrictModel
from subsume.config.wiring import WireConfig, wire_problems

NAME_PATTERN = r"^[A-Za-z_][A-Za-z0-9_]*$"
Name = Annotated[str, Field(pattern=NAME_PATTERN, description="an identifier: letters, digits, _")]
Power = Annotated[float, Field(ge=-1.0, le=1.0)]

#: Signals every robot has besides its sensors: the motor controller's own output.
ACTUATOR_SIGNALS = ("motor",)
#: Signals a backend may add (the serial link state); bindable when that backend is used.
BACKEND_SIGNALS = {"serial": ("link",), "sim": (), "fake": ()}


class BodyConfig(StrictModel):
    """The robot's chassis: a disc with two powered wheels and a passive wheel."""

    radius_m: float = Field(0.12, gt=0, description="radius of the round body, metres")
    wheel_base_m: float = Field(0.20, gt=0, description="distance between the powered wheels")
    mass_kg: float = Field(1.5, gt=0, description="mass of the body")
    max_speed_m_s: float = Field(0.25, gt=0, description="wheel surface speed at power 1.0")
    max_force_n: float = Field(12.0, gt=0, description="most force the drive can push with")
    friction: float = Field(0.7, ge=0, description="friction coefficient of the body shape")


class LinearCalibration(StrictModel):
    """``value = raw * scale + offset``: the default for light sensors (raw ADC counts)."""

    kind: Literal["linear"] = "linear"
    scale: float = Field(1.0 / 1023.0, description="units per raw count")
    offset: float = Field(0.0, description="units at raw 0")


class SharpIrCalibration(StrictModel):
    """Sharp GP2D12-style inverse curve: ``distance_m = k_vm / (volts - v0_v) - b_m``.

    Readings outside ``[min_m, max_m]`` are clamped; a voltage at or below ``v0_v`` reads
    ``max_m`` (nothing in range).
    """

    kind: Literal["sharp_ir"] = "sharp_ir"
    volts_per_count: float = Field(5.0 / 1023.0, gt=0, description="ADC volts per raw count")
    k_vm: float = Field(0.2786, gt=0, description="curve constant, volt-metres")
    v0_v: float = Field(0.1, description="voltage offset of the curve, volts")
    b_m: float = Field(0.0042, description="distance offset of the curve, metres")
    min_m: float = Field(0.10, gt=0, description="shortest distance reported, metres")
    max_m: float = Field(0.80, gt=0, description="longest distance reported, metres")


Calibration = Annotated[LinearCalibration | SharpIrCalibration, Field(discriminator="kind")]


class _SensorBase(StrictModel):
    rate_hz: float = Field(20.0, gt=0, le=1000, description="how often a reading is published")
    stale_after_periods: int = Field(
        3, ge=1, description="a signal with no update for this many periods is stale"
    )


class LightSensorConfig(_SensorBase):
    """A row of photo sensors at the front, each with a directional response."""

    kind: Literal["light"]
    count: int = Field(4, ge=1, le=8)
    angles_deg: list[float] = Field(
        default_factory=lambda: [-50.0, -15.0, 15.0, 50.0],
        description="where each sensor points, relative to the heading, degrees (+ = left)",
    )
    half_width_deg: float = Field(
        60.0, gt=0, le=180, description="angle off-axis where the response falls to zero"
    )
    noise_std: float = Field(0.005, ge=0, description="noise, in calibrated units")
    calibration: LinearCalibration = Field(default_factory=LinearCalibration)

    @model_validator(mode="after")
    def _angles_match_count(self) -> LightSensorConfig:
        if len(self.angles_deg) != self.count:
            raise ValueError(
                f"angles_deg has {len(self.angles_deg)} entries but count is {self.count}"
            )
        return self


class RangefinderConfig(_SensorBase):
    """Sharp GP2D12-like infrared rangefinders mounted on the front."""

    kind: Literal["rangefinder"]
    count: int = Field(2, ge=1, le=8)
    angles_deg: list[float] = Field(
        default_factory=lambda: [20.0, -20.0],
        description="where each sensor points, relative to the heading, degrees (+ = left)",
    )
    mount_height_m: float = Field(
        0.30, gt=0, description="height of the sensors; only obstacles this tall are seen"
    )
    noise_std_v: float = Field(0.02, ge=0, description="output noise, volts")
    calibration: SharpIrCalibration = Field(default_factory=SharpIrCalibration)

    @model_validator(mode="after")
    def _angles_match_count(self) -> RangefinderConfig:
        if len(self.angles_deg) != self.count:
            raise ValueError(
                f"angles_deg has {len(self.angles_deg)} entries but count is {self.count}"
            )
        return self


class WheelEncoderConfig(_SensorBase):
    """A passive (unpowered) wheel with an encoder: counts ticks of the body's real travel."""

    kind: Literal["wheel_encoder"]
    rate_hz: float = Field(10.0, gt=0, le=1000, description="how often a reading is published")
    ticks_per_m: float = Field(400.0, gt=0, description="encoder ticks per metre of travel")


class BumpSensorConfig(_SensorBase):
    """A front bumper with two switches: ``(left, right)``, each true while pressed.

    A touch within ``arc_deg`` of the heading closes the switch on its side; one within
    ``both_within_deg`` of straight ahead pushes the whole bumper in and closes both.
    """

    kind: Literal["bump"]
    rate_hz: float = Field(50.0, gt=0, le=1000, description="how often a reading is published")
    arc_deg: float = Field(
        180.0, gt=0, le=360, description="width of the bumper, centred on the heading, degrees"
    )
    both_within_deg: float = Field(
        10.0, ge=0, description="a touch this close to straight ahead closes both switches"
    )

    @property
    def count(self) -> int:
        """Readings per value: the left and the right switch."""
        return 2


SensorConfig = Annotated[
    LightSensorConfig | RangefinderConfig | WheelEncoderConfig | BumpSensorConfig,
    Field(discriminator="kind"),
]


class DutyRule(StrictModel):
    """While ``behaviour`` wins, the motors are switched off on every ``off_every``-th iteration."""

    behaviour: Name
    off_every: int = Field(ge=2, description="N: motors off on iterations N, 2N, 3N, ... of a win")


class MotorConfig(StrictModel):
    """Differential-drive motor control: named moves and duty rules."""

    rate_hz: float = Field(20.0, gt=0, le=1000, description="control iterations per second")
    moves: dict[Name, tuple[Power, Power]] = Field(
        description="move name -> (left, right) motor powers in [-1, 1]; 'stop' is implicit"
    )
    duty: list[DutyRule] = Field(default_factory=list)
    late_after_periods: float = Field(
        5.0, gt=1, description="in real time, an iteration this many periods late is reported"
    )
    trigger: Literal["periodic", "on_change"] = Field(
        "periodic",
        description="periodic: the winner is applied at each iteration; on_change: also at"
        " once, in the same instant, whenever a proposal changes",
    )

    @model_serializer(mode="wrap")
    def _dump(self, handler: SerializerFunctionWrapHandler) -> dict[str, Any]:
        return _without_defaults(self, handler(self), ("trigger",))

    @field_validator("moves")
    @classmethod
    def _stop_is_reserved(
        cls, moves: dict[str, tuple[float, float]]
    ) -> dict[str, tuple[float, float]]:
        if "stop" in moves and moves["stop"] != (0.0, 0.0):
            raise ValueError("'stop' is reserved for (0, 0)")
        return moves


class BehaviourConfig(StrictModel):
    """One layer of the stack."""

    name: Name
    type: str = Field(
        description="a registered short name (light_seek) or an import path (pkg.mod:Class)"
    )
    priority: int = Field(description="higher wins; unique within the stack")
    inputs: dict[Name, Name] = Field(
        default_factory=dict, description="input slot of the behaviour -> signal name"
    )
    params: dict[str, Any] = Field(default_factory=dict, description="the behaviour type's params")
    enabled: bool = True
    min_hold_s: float = Field(
        0.0, ge=0, description="once it wins, it keeps control at least this long, seconds"
    )
    cooldown_s: float = Field(
        0.0, ge=0, description="after it loses control, it cannot win for this long, seconds"
    )
    preempts: bool = Field(False, description="may take control from a committed layer")

    @model_serializer(mode="wrap")
    def _dump(self, handler: SerializerFunctionWrapHandler) -> dict[str, Any]:
        return _without_defaults(self, handler(self), COMMITMENT_FIELDS)


class SimBackendConfig(StrictModel):
    """Run against the pymunk simulator."""

    type: Literal["sim"] = "sim"
    arena: str | None = Field(None, description="arena file, relative to the robot file")
    physics_dt_s: float = Field(0.01, gt=0, le=0.05, description="physics step, seconds")


class SerialBackendConfig(StrictModel):
    """Run against real hardware over a serial port."""

    type: Literal["serial"] = "serial"
    port: str | None = Field(None, description="serial device, e.g. /dev/ttyACM0")
    baud: int = Field(115200, gt=0)
    report_period_ms: int = Field(20, ge=5, le=1000, description="SENSORS period asked of firmware")
    motor_timeout_ms: int = Field(250, ge=20, le=5000, description="firmware stops motors after")
    stale_after_periods: int = Field(3, ge=1, description="link stale after this many missed")
    hello_timeout_s: float = Field(2.0, gt=0, description="give up waiting for HELLO after")
    reconnect_backoff_s: tuple[float, float] = Field(
        (0.1, 2.0), description="first and longest wait between reconnection attempts"
    )


class FakeBackendConfig(StrictModel):
    """A scripted backend for tests: sensor values come from a script."""

    type: Literal["fake"] = "fake"


BackendConfig = Annotated[
    SimBackendConfig | SerialBackendConfig | FakeBackendConfig, Field(discriminator="type")
]


class RobotConfig(StrictModel):
    """A whole robot file."""

    robot: Name = Field(description="the robot's name")
    description: str = ""
    body: BodyConfig = Field(default_factory=BodyConfig)
    sensors: dict[Name, SensorConfig] = Field(default_factory=dict)
    motor: MotorConfig
    behaviours: list[BehaviourConfig] = Field(min_length=1)
    wires: list[WireConfig] = Field(
        default_factory=list, description="suppressor and inhibitor nodes between layers"
    )
    backend: BackendConfig = Field(default_factory=SimBackendConfig)

    @model_serializer(mode="wrap")
    def _dump(self, handler: SerializerFunctionWrapHandler) -> dict[str, Any]:
        return _without_defaults(self, handler(self), ("wires",))

    @property
    def strict_priority(self) -> bool:
        """True when arbitration is the plain priority pick: no wires, no commitment."""
        return not self.wires and not any(
            b.min_hold_s or b.cooldown_s or b.preempts for b in self.behaviours
        )

    def signal_names(self) -> tuple[str, ...]:
        """Every signal a behaviour may bind to with this robot's backend."""
        return (
            *self.sensors,
            *ACTUATOR_SIGNALS,
            *BACKEND_SIGNALS.get(self.backend.type, ()),
        )

    def reference_problems(self) -> list[tuple[tuple[str | int, ...], str]]:
        """Cross-reference problems, each with the field path it belongs to.

        Kept out of pydantic validation so that every problem keeps its own path (and so
        its own line number when loaded from a file).
        """
        problems: list[tuple[tuple[str | int, ...], str]] = []
        reserved = set(ACTUATOR_SIGNALS) | {s for v in BACKEND_SIGNALS.values() for s in v}
        for name in self.sensors:
            if name in reserved:
                problems.append((("sensors", name), f"'{name}' is a reserved signal name"))
        seen_names: dict[str, int] = {}
        seen_prio: dict[int, int] = {}
        signals = set(self.signal_names())
        for i, b in enumerate(self.behaviours):
            if b.name in seen_names:
                problems.append((("behaviours", i, "name"), f"duplicate behaviour name '{b.name}'"))
            seen_names.setdefault(b.name, i)
            if b.priority in seen_prio:
                other = self.behaviours[seen_prio[b.priority]].name
                problems.append(
                    (
                        ("behaviours", i, "priority"),
                        f"priority {b.priority} is already used by '{other}'; priorities must"
                        " be unique",
                    )
                )
            seen_prio.setdefault(b.priority, i)
            for slot, sig in b.inputs.items():
                if sig not in signals:
                    known = ", ".join(sorted(signals)) or "none"
                    problems.append(
                        (
                            ("behaviours", i, "inputs", slot),
                            f"no signal named '{sig}' (declared signals: {known})",
                        )
                    )
        for j, rule in enumerate(self.motor.duty):
            if rule.behaviour not in seen_names:
                problems.append(
                    (("motor", "duty", j, "behaviour"), f"no behaviour named '{rule.behaviour}'")
                )
        problems.extend(wire_problems(self.wires, {b.name: b.priority for b in self.behaviours}))
        return problems


#: Per-behaviour fields of committed arbitration (see docs/arbitration.md).
COMMITMENT_FIELDS = ("min_hold_s", "cooldown_s", "preempts")


def _without_defaults(model: StrictModel, dumped: Any, fields: tuple[str, ...]) -> dict[str, Any]:
    """``dumped`` less those of ``fields`` that hold their default.

    The arbitration fields came after traces and digests of robot files existed: leaving
    them out at their defaults keeps every earlier robot's dump, and trace, byte for byte.
    """
    out = dict(dumped)
    for name in fields:
        if getattr(model, name) == type(model).model_fields[name].get_default(
            call_default_factory=True
        ):
            out.pop(name, None)
    return out


def clamp_power(value: float) -> float:
    """Clamp a power to [-1, 1]; NaN becomes 0 so a broken behaviour can never drive."""
    if math.isnan(value):
        return 0.0
    return max(-1.0, min(1.0, value))
