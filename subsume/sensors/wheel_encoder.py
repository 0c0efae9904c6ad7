"""The ``wheel_encoder`` sensor kind: a passive wheel's encoder, counting real travel."""

from __future__ import annotations

import math
from typing import ClassVar, Literal

from pydantic import Field

from subsume.schema.sensor import BoardInput, SensorConfig, SensorView, SimWorld, WireFormat

__all__ = ["WheelEncoderConfig", "WheelEncoderModel"]


class WheelEncoderConfig(SensorConfig):
    """A passive (unpowered) wheel with an encoder: counts ticks of the body's real travel.

    Its value is the tick count (an int), negative going backwards.
    """

    kind: Literal["wheel_encoder"]
    rate_hz: float = Field(10.0, ge=0.01, le=1000, description="how often a reading is published")
    ticks_per_m: float = Field(
        400.0, ge=0.001, le=1e6, description="encoder ticks per metre of travel"
    )

    board_input: ClassVar[BoardInput | None] = "counter"

    def wire(self) -> WireFormat:
        return WireFormat("i32", 1, "ticks", 1.0 / self.ticks_per_m)

    def view(self, body_radius_m: float) -> SensorView:
        return SensorView(unit="ticks")

    def sim_model(self, name: str, world: SimWorld) -> WheelEncoderModel:
        return WheelEncoderModel(self, world)


class WheelEncoderModel:
    """The passive wheel's encoder: ticks of the body's real travel, negative going back."""

    def __init__(self, cfg: WheelEncoderConfig, world: SimWorld) -> None:
        self._ticks_per_m = cfg.ticks_per_m
        self._state = world.state

    def read(self) -> tuple[int, ...]:
        return (math.floor(self._state.travel_m * self._ticks_per_m),)
