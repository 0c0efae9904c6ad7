"""What a sensor kind's author needs: the base model every kind extends and what it is
given (from :mod:`subsume.schema.sensor`, where the configuration schema keeps them)."""

from __future__ import annotations

from subsume.schema.sensor import (
    BoardInput,
    Converter,
    Degrees,
    ElementPose,
    Mount,
    RowSensorConfig,
    SensorConfig,
    SensorView,
    SimSensor,
    SimWorld,
    WireFormat,
)

__all__ = [
    "BoardInput",
    "Converter",
    "Degrees",
    "ElementPose",
    "Mount",
    "RowSensorConfig",
    "SensorConfig",
    "SensorView",
    "SimSensor",
    "SimWorld",
    "WireFormat",
]
