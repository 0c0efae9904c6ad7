"""Sensor kinds: one module per kind, each a :class:`~subsume.schema.sensor.SensorConfig`.

Built-in kinds are found by short name through :data:`subsume.schema.plugins.SENSOR_KINDS`; a
third-party package adds one under the entry-point group ``subsume.sensors``.
"""

from __future__ import annotations

from subsume.schema.sensor import Mount, SensorConfig, SensorView, WireFormat

__all__ = ["Mount", "SensorConfig", "SensorView", "WireFormat"]
