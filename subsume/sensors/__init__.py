"""Sensor kinds: one module per kind, each a :class:`~subsume.sensors.base.SensorConfig`.

Built-in kinds are found by short name through :data:`subsume.plugins.SENSOR_KINDS`; a
third-party package adds one under the entry-point group ``subsume.sensors``.
"""

from __future__ import annotations

from subsume.sensors.base import Mount, SensorConfig, SensorView, WireFormat

__all__ = ["Mount", "SensorConfig", "SensorView", "WireFormat"]
