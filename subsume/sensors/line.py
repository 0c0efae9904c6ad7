"""The ``line`` sensor kind: a row of downward reflectance sensors that sees tape on the floor.

Each element shines on the floor just under it and reads how much comes back: 1 over a white
floor, near 0 over black tape (the arena's ``floor_reflectance`` and each ``tape:`` line's
``reflectance``). The raw reading is a 10-bit ADC count per element, proportional to the
reflectance, with seeded noise; the value is the reflectance, 0 to 1.

The row lies across the body, ``spacing_m`` apart, centred ``setback_m`` behind the front
edge (or at ``mount``, turned by its heading; or one mount per element). Element 0 is the
rightmost, like the other kinds' angles: a higher index is further to the left.

>>> [round(p.y_m, 3) for p in LineSensorConfig(kind="line", count=3).element_poses(0.1)]
[-0.015, 0.0, 0.015]
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, ClassVar, Literal

from pydantic import Field

from subsume.schema.sensor import (
    ADC_MAX,
    BoardInput,
    Converter,
    ElementPose,
    SensorConfig,
    SensorView,
    SimWorld,
    WireFormat,
    floats_check,
    to_counts,
)

if TYPE_CHECKING:
    from subsume.schema.robot import BodyConfig

__all__ = ["LineSensorConfig", "LineSensorModel"]


class LineSensorConfig(SensorConfig):
    """A row of downward reflectance sensors across the front of the body."""

    kind: Literal["line"]
    board_input: ClassVar[BoardInput | None] = "analog"

    rate_hz: float = Field(50.0, gt=0, le=1000, description="how often a reading is published")
    count: int = Field(5, ge=1, le=32, description="how many sensors in the row")
    spacing_m: float = Field(0.015, gt=0, le=1, description="distance between neighbours")
    setback_m: float = Field(
        0.02, ge=0, le=10, description="the row's centre is this far behind the front edge"
    )
    noise_std: float = Field(0.02, ge=0, le=1, description="noise, in reflectance units")

    def elements(self) -> int:
        return self.count

    def initial_value(self) -> tuple[float, ...]:
        # Bare floor under every sensor until the first reading.
        return (1.0,) * self.count

    def converter(self, body: BodyConfig) -> Converter:
        return _reflectance

    def check_value(self, value: Any) -> str | None:
        return floats_check(value, self.count, 0.0, 1.0)

    def wire(self) -> WireFormat:
        return WireFormat("u16", self.count, "adc", 1.0 / ADC_MAX)

    def element_poses(self, body_radius_m: float) -> list[ElementPose]:
        mount = self.mount
        if isinstance(mount, list):
            return [ElementPose(m.x_m, m.y_m, math.radians(m.heading_deg)) for m in mount]
        if mount is None:
            cx, cy, heading = body_radius_m - self.setback_m, 0.0, 0.0
        else:
            cx, cy, heading = mount.x_m, mount.y_m, math.radians(mount.heading_deg)
        # Across the row's heading: its left is (-sin, cos).
        lx, ly = -math.sin(heading), math.cos(heading)
        middle = 0.5 * (self.count - 1)
        return [
            ElementPose(
                cx + lx * (i - middle) * self.spacing_m,
                cy + ly * (i - middle) * self.spacing_m,
                heading,
            )
            for i in range(self.count)
        ]

    def view(self, body_radius_m: float) -> SensorView:
        return SensorView(
            bar=(0.0, 1.0), poses=tuple(self.element_poses(body_radius_m)), marker="dot"
        )

    def sim_model(self, name: str, world: SimWorld) -> LineSensorModel:
        return LineSensorModel(self, world, name)


def _reflectance(raws: tuple[int, ...]) -> tuple[float, ...]:
    return tuple([raw / ADC_MAX for raw in raws])


class LineSensorModel:
    """The line sensors' simulator model: 10-bit ADC counts of the floor under each one."""

    def __init__(self, cfg: LineSensorConfig, world: SimWorld, name: str = "line") -> None:
        self._to_counts = to_counts
        self._points = [(p.x_m, p.y_m) for p in cfg.element_poses(world.body_radius_m)]
        self._world = world
        self._state = world.state
        self._noise = world.noise(f"sensor:{name}")
        self._noise_std = cfg.noise_std

    def floor_points(self) -> list[tuple[float, float]]:
        """Where each sensor looks on the floor, in arena coordinates."""
        s = self._state
        x, y, ch, sh = s.x_m, s.y_m, s.cos_h, s.sin_h
        return [(x + ch * mx - sh * my, y + sh * mx + ch * my) for mx, my in self._points]

    def reflectances(self) -> list[float]:
        """Noise-free reflectance under each sensor, 0 to 1."""
        floor = self._world.floor_reflectance
        return [floor(px, py) for px, py in self.floor_points()]

    def read(self) -> tuple[int, ...]:
        """Raw ADC counts, one per sensor."""
        return self._to_counts(self.reflectances(), self._noise, self._noise_std, 0.0, ADC_MAX)
