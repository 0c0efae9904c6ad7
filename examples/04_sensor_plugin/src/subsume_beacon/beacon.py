"""The ``beacon`` sensor kind: the bearing of the lit lamp's infrared beacon, if in view.

A rotating-slit IR receiver reports where, across its field of view, the beacon appears:
raw, a signed 16-bit bearing in hundredths of a degree, or ``NO_BEACON`` when the beacon is
out of view or out of range. Its value is the bearing in degrees (+ = left), or None.
"""

from __future__ import annotations

import math
from typing import Any, Literal

from pydantic import Field

import subsume

__all__ = ["NO_BEACON", "BeaconConfig", "BeaconModel"]

#: The raw value the receiver sends when it sees no beacon.
NO_BEACON = -32768


class BeaconConfig(subsume.SensorConfig):
    """An IR beacon finder looking out from its mount over ``field_deg``."""

    kind: Literal["beacon"]
    field_deg: float = Field(90.0, gt=0, le=360, description="field of view, degrees")
    range_m: float = Field(3.0, gt=0, le=100, description="farthest beacon seen, metres")
    noise_deg: float = Field(1.0, ge=0, le=45, description="bearing noise, degrees")

    def initial_value(self) -> float | None:
        return None

    def converter(self, body: Any) -> Any:
        def bearing(raw: tuple[int, ...]) -> float | None:
            return None if raw[0] == NO_BEACON else raw[0] / 100.0

        return bearing

    def check_value(self, value: Any) -> str | None:
        if value is None:
            return None
        half = 0.5 * self.field_deg + 5 * self.noise_deg
        if isinstance(value, float) and math.isfinite(value) and abs(value) <= half:
            return None
        return f"None or a bearing within +-{half:g} degrees"

    def wire(self) -> subsume.WireFormat:
        return subsume.WireFormat("i16", 1, "cdeg", 0.01)

    def view(self, body_radius_m: float) -> subsume.SensorView:
        return subsume.SensorView(unit="deg", poses=tuple(self.element_poses(body_radius_m)))

    def sim_model(self, name: str, world: Any) -> BeaconModel:
        return BeaconModel(self, world, name)


class BeaconModel:
    """The beacon finder in the simulator: the lit lamp's bearing from the sensor's mount."""

    def __init__(self, cfg: BeaconConfig, world: Any, name: str) -> None:
        self._cfg = cfg
        self._world = world
        (pose,) = cfg.element_poses(world.body_radius_m)
        self._pose = pose
        self._noise = world.noise(f"sensor:{name}")

    def read(self) -> tuple[int, ...]:
        world, cfg, pose = self._world, self._cfg, self._pose
        s = world.state
        if s.lit_lamp is None:
            return (NO_BEACON,)
        lamp = world.lamps[s.lit_lamp]
        sx = s.x_m + s.cos_h * pose.x_m - s.sin_h * pose.y_m
        sy = s.y_m + s.sin_h * pose.x_m + s.cos_h * pose.y_m
        if math.hypot(lamp.x_m - sx, lamp.y_m - sy) > cfg.range_m:
            return (NO_BEACON,)
        look = s.heading_rad + pose.heading_rad
        off = math.degrees(
            math.remainder(math.atan2(lamp.y_m - sy, lamp.x_m - sx) - look, math.tau)
        )
        if abs(off) > 0.5 * cfg.field_deg:
            return (NO_BEACON,)
        noisy = off + cfg.noise_deg * self._noise.take()
        return (max(-32767, min(32767, round(noisy * 100))),)
