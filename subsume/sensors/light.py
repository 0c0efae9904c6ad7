"""The ``light`` sensor kind: a row of photo sensors with a directional response.

In the simulator the intensity at each sensor is the room's ambient light plus, for the lit
lamp, ``gain * lobe(off-axis) / (r² + d0²)``: inverse-square over the horizontal distance
``r`` from the sensor to the lamp, with ``d0²`` the squared height of the bulb over the
sensor plus the bulb's size (so it stays finite next to the lamp), and a cosine lobe that
falls to zero ``half_width_deg`` off the sensor's axis (see docs/configuration.md).
A bucket taller than the bulb on the line from the body to the lamp shadows every sensor.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, ClassVar, Literal

from pydantic import Field, model_validator

from subsume.schema.sensor import (
    BoardInput,
    Converter,
    Degrees,
    RowSensorConfig,
    SensorView,
    SimWorld,
    WireFormat,
    floats_check,
    to_counts,
)
from subsume.sensors.calibration import LinearCalibration

if TYPE_CHECKING:
    from subsume.schema.robot import BodyConfig

__all__ = ["LightSensorConfig", "LightSensorModel"]


class LightSensorConfig(RowSensorConfig):
    """A row of photo sensors at the front, each with a directional response."""

    kind: Literal["light"]
    count: int = Field(4, ge=1, le=16)
    angles_deg: list[Degrees] = Field(
        default_factory=lambda: [-50.0, -15.0, 15.0, 50.0],
        description="where each sensor points, relative to the heading, degrees (+ = left)",
    )
    half_width_deg: float = Field(
        60.0, gt=0, le=180, description="angle off-axis where the response falls to zero"
    )
    noise_std: float = Field(0.005, ge=0, le=10, description="noise, in calibrated units")
    calibration: LinearCalibration = Field(default_factory=LinearCalibration)

    board_input: ClassVar[BoardInput | None] = "analog"

    @model_validator(mode="after")
    def _scale_is_not_zero(self) -> LightSensorConfig:
        if self.calibration.scale == 0:
            raise ValueError("calibration.scale must not be 0")
        return self

    def initial_value(self) -> tuple[float, ...]:
        return (0.0,) * self.count

    def converter(self, body: BodyConfig) -> Converter:
        return self.calibration.converter()

    def check_value(self, value: Any) -> str | None:
        return floats_check(value, self.count)

    def wire(self) -> WireFormat:
        return WireFormat("u16", self.count, "adc", self.calibration.scale)

    def view(self, body_radius_m: float) -> SensorView:
        return SensorView(
            bar=(0.0, 1.0), poses=tuple(self.element_poses(body_radius_m)), marker="dot"
        )

    def sim_model(self, name: str, world: SimWorld) -> LightSensorModel:
        return LightSensorModel(self, world, name)


class LightSensorModel:
    """The light sensors' simulator model: raw 10-bit ADC counts, one per sensor."""

    def __init__(self, cfg: LightSensorConfig, world: SimWorld, name: str = "light") -> None:
        self._to_counts = to_counts
        poses = cfg.element_poses(world.body_radius_m)
        self._elements = [
            (p.x_m, p.y_m, math.cos(p.heading_rad), math.sin(p.heading_rad)) for p in poses
        ]
        self._lamps = tuple(world.lamps)
        self._ambient = world.ambient
        self._state = world.state
        self._noise = world.noise(f"sensor:{name}")
        self._noise_std = cfg.noise_std
        self._half_width = math.radians(cfg.half_width_deg)
        self._lobe = 0.5 * math.pi / self._half_width
        self._offset = cfg.calibration.offset
        self._inv_scale = 1.0 / cfg.calibration.scale

    def intensities(self) -> list[float]:
        """Noise-free intensities, in calibrated units, one per sensor."""
        s = self._state
        lit = s.lit_lamp
        ambient = self._ambient
        if lit is None:
            return [ambient] * len(self._elements)
        lamp = self._lamps[lit]
        x, y = s.x_m, s.y_m
        lx, ly = lamp.x_m, lamp.y_m
        if lamp.shadowed is not None and lamp.shadowed(x, y):
            return [ambient] * len(self._elements)
        ch, sh = s.cos_h, s.sin_h
        half_width, lobe = self._half_width, self._lobe
        gain, d0 = lamp.gain_m2, lamp.d0_m2
        acos, cos, sqrt = math.acos, math.cos, math.sqrt
        out: list[float] = []
        for mx, my, ca, sa in self._elements:
            ux = ch * ca - sh * sa
            uy = sh * ca + ch * sa
            dx = lx - (x + ch * mx - sh * my)
            dy = ly - (y + sh * mx + ch * my)
            r2 = dx * dx + dy * dy
            if r2 > 0.0:
                cos_off = (dx * ux + dy * uy) / sqrt(r2)
                off = acos(-1.0 if cos_off < -1.0 else 1.0 if cos_off > 1.0 else cos_off)
            else:
                off = 0.0
            if off < half_width:
                out.append(ambient + gain * cos(off * lobe) / (r2 + d0))
            else:
                out.append(ambient)
        return out

    def read(self) -> tuple[int, ...]:
        """Raw ADC counts, one per sensor."""
        return self._to_counts(
            self.intensities(), self._noise, self._noise_std, self._offset, self._inv_scale
        )
