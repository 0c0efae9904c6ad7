"""The ``odometry`` sensor kind: the pose estimate a host integrates from the wheel encoders.

The raw reading is two signed 32-bit tick counters, one per powered wheel. They count how far
each wheel has turned, not how far the body moved: a robot pushing against a wall spins its
wheels and the estimate runs ahead of the true pose, which is the real slip error of
odometry. Each wheel's diameter also differs a little from the nominal one (a per-seed
``wheel_scale_std`` error), so the estimate drifts even without slip.

The value is ``(x_m, y_m, heading_rad)`` relative to the start: x forward along the start
heading, y to its left, the heading in [-pi, pi]. The converter integrates the ticks with the
body's ``wheel_base_m`` and keeps its pose between readings, so each run gets a fresh one.

>>> from subsume.schema.robot import BodyConfig
>>> convert = OdometryConfig(kind="odometry").converter(BodyConfig())
>>> convert((1000, 1000))
(1.0, 0.0, 0.0)
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, ClassVar, Literal

from pydantic import Field

from subsume.schema.sensor import (
    BoardInput,
    Converter,
    SensorConfig,
    SensorView,
    SimWorld,
    WireFormat,
    floats_check,
)

if TYPE_CHECKING:
    from subsume.schema.robot import BodyConfig

__all__ = ["OdometryConfig", "OdometryModel"]


class OdometryConfig(SensorConfig):
    """Encoders on both powered wheels, integrated into a pose estimate on the host."""

    kind: Literal["odometry"]
    board_input: ClassVar[BoardInput | None] = "counter"

    ticks_per_m: float = Field(
        1000.0, gt=0, le=1e6, description="encoder ticks per metre of nominal wheel travel"
    )
    wheel_scale_std: float = Field(
        0.01,
        ge=0,
        le=0.5,
        description="spread of each wheel's real size against the nominal one (0.01: 1%)",
    )

    def elements(self) -> int:
        # Two raw counters (left, right); the value is the three-number pose.
        return 2

    def initial_value(self) -> tuple[float, float, float]:
        return (0.0, 0.0, 0.0)

    def converter(self, body: BodyConfig) -> Converter:
        return _Integrator(self.ticks_per_m, body.wheel_base_m)

    def check_value(self, value: Any) -> str | None:
        return floats_check(value, 3)

    def wire(self) -> WireFormat:
        return WireFormat("i32", 2, "ticks", 1.0 / self.ticks_per_m)

    def view(self, body_radius_m: float) -> SensorView:
        return SensorView(unit="m, m, rad")

    def sim_model(self, name: str, world: SimWorld) -> OdometryModel:
        return OdometryModel(self, world, name)


class _Integrator:
    """Dead reckoning from two tick counters, one reading after another (midpoint rule)."""

    __slots__ = ("_base", "_heading", "_last", "_per_tick", "_x", "_y")

    def __init__(self, ticks_per_m: float, wheel_base_m: float) -> None:
        self._per_tick = 1.0 / ticks_per_m
        self._base = wheel_base_m
        self._last: tuple[int, int] = (0, 0)
        self._x = self._y = self._heading = 0.0

    def __call__(self, raw: tuple[int, ...]) -> tuple[float, float, float]:
        left, right = raw[0], raw[1]
        dl = (left - self._last[0]) * self._per_tick
        dr = (right - self._last[1]) * self._per_tick
        self._last = (left, right)
        ds = 0.5 * (dl + dr)
        dh = (dr - dl) / self._base
        mid = self._heading + 0.5 * dh
        self._x += ds * math.cos(mid)
        self._y += ds * math.sin(mid)
        self._heading = math.remainder(self._heading + dh, math.tau)
        return (self._x, self._y, self._heading)


class OdometryModel:
    """The wheel encoders' simulator model: ticks of each powered wheel's own turning."""

    def __init__(self, cfg: OdometryConfig, world: SimWorld, name: str = "odometry") -> None:
        self._state = world.state
        scale = world.noise(f"sensor:{name}:scale")
        std = cfg.wheel_scale_std
        # A wheel a little larger than nominal turns fewer times (fewer ticks) per metre.
        self._left_per_m = cfg.ticks_per_m / (1.0 + std * scale.take())
        self._right_per_m = cfg.ticks_per_m / (1.0 + std * scale.take())

    def read(self) -> tuple[int, ...]:
        """``(left, right)`` tick counters, negative going backwards."""
        s = self._state
        return (
            math.floor(s.left_wheel_m * self._left_per_m),
            math.floor(s.right_wheel_m * self._right_per_m),
        )
