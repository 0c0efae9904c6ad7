"""Pydantic models of a robot file: body, sensors, motor, behaviours and backend.

Units are in the field names (``rate_hz``, ``radius_m``); defaults live here and nowhere else.
"""

from __future__ import annotations

import math
import types
from typing import Annotated, Any, Literal

from pydantic import (
    BeforeValidator,
    Field,
    SerializeAsAny,
    SerializerFunctionWrapHandler,
    field_validator,
    model_serializer,
)

from subsume.schema.backend import BackendConfig
from subsume.schema.base import StrictModel, plugin_model
from subsume.schema.hardware import HardwareConfig, hardware_problems
from subsume.schema.sensor import Mount, SensorConfig
from subsume.schema.wiring import WireConfig, wire_problems
from subsume.suggest import did_you_mean

NAME_PATTERN = r"^[A-Za-z_][A-Za-z0-9_]*$"
Name = Annotated[str, Field(pattern=NAME_PATTERN, description="an identifier: letters, digits, _")]
Power = Annotated[float, Field(ge=-1.0, le=1.0)]

#: Signals every robot has besides its sensors: the motor controller's own output.
ACTUATOR_SIGNALS = ("motor",)


class BodyConfig(StrictModel):
    """The robot's chassis: a disc with two powered wheels and a passive wheel."""

    radius_m: float = Field(0.12, ge=0.005, le=5, description="radius of the round body, metres")
    wheel_base_m: float = Field(
        0.20, ge=0.005, le=10, description="distance between the powered wheels"
    )
    mass_kg: float = Field(1.5, ge=0.001, le=10_000, description="mass of the body")
    max_speed_m_s: float = Field(
        0.25, ge=0.001, le=100, description="wheel surface speed at power 1.0"
    )
    max_force_n: float = Field(
        12.0, ge=0.001, le=100_000, description="most force the drive can push with"
    )
    traction_n: float | None = Field(
        None,
        ge=0.001,
        le=100_000,
        description=(
            "most force the floor takes from the wheels before they slip; null: max_force_n"
            " (the wheels stall with their motors rather than spin)"
        ),
    )
    friction: float = Field(0.7, ge=0, le=10, description="friction coefficient of the body shape")


SensorConfigField = Annotated[
    SerializeAsAny[SensorConfig], BeforeValidator(plugin_model("SENSOR_KINDS", "kind"))
]
BackendConfigField = Annotated[
    SerializeAsAny[BackendConfig], BeforeValidator(plugin_model("BACKENDS", "type"))
]


class DutyRule(StrictModel):
    """While ``behaviour`` wins, the motors are switched off on every ``off_every``-th iteration."""

    behaviour: Name
    off_every: int = Field(
        ge=2, le=1_000_000, description="N: motors off on iterations N, 2N, 3N, ... of a win"
    )


class MotorConfig(StrictModel):
    """Differential-drive motor control: named moves and duty rules."""

    rate_hz: float = Field(20.0, ge=0.1, le=1000, description="control iterations per second")
    moves: dict[Name, tuple[Power, Power]] = Field(
        description="move name -> (left, right) motor powers in [-1, 1]; 'stop' is implicit"
    )
    duty: list[DutyRule] = Field(default_factory=list)
    late_after_periods: float = Field(
        5.0,
        gt=1,
        le=1000,
        description="in real time, an iteration this many periods late is reported",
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
    priority: int = Field(ge=-(10**9), le=10**9, description="higher wins; unique within the stack")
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


def _default_backend() -> BackendConfig:
    # By name through the registry: config stays below every backend that plugs into it.
    from subsume.schema.plugins import BACKENDS

    return BACKENDS.resolve("sim").model_validate({})


class RobotConfig(StrictModel):
    """A whole robot file."""

    robot: Name = Field(description="the robot's name")
    description: str = ""
    body: BodyConfig = Field(default_factory=BodyConfig)
    plugins: list[str] = Field(
        default_factory=list,
        description=(
            "modules to import before the rest of the file is checked, so that the behaviour"
            " types, sensor kinds, backends and missions they register can be named here;"
            " a module is looked for beside the robot file first"
        ),
    )
    sensors: dict[Name, SensorConfigField] = Field(default_factory=dict)
    motor: MotorConfig
    behaviours: list[BehaviourConfig] = Field(min_length=1)
    wires: list[WireConfig] = Field(
        default_factory=list, description="suppressor and inhibitor nodes between layers"
    )
    backend: BackendConfigField = Field(default_factory=_default_backend)
    backends: list[BackendConfigField] = Field(
        default_factory=list,
        description=(
            "the settings of other backends this robot can run on, each with its type;"
            " 'run --backend TYPE' takes them from here (docs/hardware.md)"
        ),
    )
    hardware: HardwareConfig | None = Field(
        None, description="the board and its wiring, for subsume firmware (docs/hardware.md)"
    )

    @model_serializer(mode="wrap")
    def _dump(self, handler: SerializerFunctionWrapHandler) -> dict[str, Any]:
        return _without_defaults(self, handler(self), ("wires", "backends", "hardware"))

    @property
    def strict_priority(self) -> bool:
        """True when arbitration is the plain priority pick: no wires, no commitment."""
        return not self.wires and not any(
            b.min_hold_s or b.cooldown_s or b.preempts for b in self.behaviours
        )

    def signal_names(self) -> tuple[str, ...]:
        """Every signal a behaviour may bind to with this robot's backend."""
        return (*self.sensors, *ACTUATOR_SIGNALS, *self.backend.signals())

    def reference_problems(self) -> list[tuple[tuple[str | int, ...], str]]:
        """Cross-reference problems, each with the field path it belongs to.

        Kept out of pydantic validation so that every problem keeps its own path (and so
        its own line number when loaded from a file).
        """
        problems: list[tuple[tuple[str | int, ...], str]] = []
        reserved = {*ACTUATOR_SIGNALS, *self.backend.signals()}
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
                            f"no signal named '{sig}' (declared signals: {known})"
                            + did_you_mean(sig, signals),
                        )
                    )
        for j, rule in enumerate(self.motor.duty):
            if rule.behaviour not in seen_names:
                problems.append(
                    (
                        ("motor", "duty", j, "behaviour"),
                        f"no behaviour named '{rule.behaviour}'"
                        + did_you_mean(rule.behaviour, seen_names),
                    )
                )
        problems.extend(wire_problems(self.wires, {b.name: b.priority for b in self.behaviours}))
        seen_types: dict[str, tuple[str | int, ...]] = {self.backend.type: ("backend", "type")}
        for k, settings in enumerate(self.backends):
            if settings.type in seen_types:
                where = ".".join(map(str, seen_types[settings.type]))
                message = f"backend '{settings.type}' is already set in {where}"
                problems.append((("backends", k, "type"), message))
            seen_types.setdefault(settings.type, ("backends", k, "type"))
        for settings in (self.backend, *self.backends):
            problems.extend(settings.problems(self))
        problems.extend(hardware_problems(self))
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


def __getattr__(name: str) -> Any:
    # The models of the built-in sensor kinds and backends moved to their plug-in modules;
    # these names keep code written against the old layout working.
    moved = {
        "LightSensorConfig": "subsume.sensors.light",
        "RangefinderConfig": "subsume.sensors.rangefinder",
        "WheelEncoderConfig": "subsume.sensors.wheel_encoder",
        "BumpSensorConfig": "subsume.sensors.bump",
        "LinearCalibration": "subsume.sensors.calibration",
        "SharpIrCalibration": "subsume.sensors.calibration",
        "SimBackendConfig": "subsume.backends.sim.config",
        "SerialBackendConfig": "subsume.backends.serial.config",
        "FakeBackendConfig": "subsume.backends.fake",
    }
    if name in moved:
        import importlib

        return getattr(importlib.import_module(moved[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "ACTUATOR_SIGNALS",
    "BehaviourConfig",
    "BodyConfig",
    "DutyRule",
    "MotorConfig",
    "Mount",
    "RobotConfig",
    "clamp_power",
]


def robot_schema() -> dict[str, Any]:
    """The JSON Schema of robot files, with every sensor kind and backend known now."""
    from pydantic import create_model

    from subsume.schema.base import closed_union

    sensors: Any = types.GenericAlias(dict, (Name, closed_union("SENSOR_KINDS", "kind")))
    backends: Any = types.GenericAlias(list, (closed_union("BACKENDS", "type"),))
    model = create_model(
        "RobotConfig",
        __base__=RobotConfig,
        sensors=(sensors, Field(default_factory=dict)),
        backend=(closed_union("BACKENDS", "type"), Field(default_factory=_default_backend)),
        backends=(backends, Field(default_factory=list)),
    )
    return model.model_json_schema()
