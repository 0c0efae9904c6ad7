"""The ``heading`` sensor kind: a compass or IMU's yaw, degrees, with noise and slow drift.

The value is the yaw in degrees in [-180, 180), counter-clockwise: from the arena's +x axis
(``reference: arena``, a compass) or from the heading at the start (``reference: start``, a
gyro-integrating IMU). Its error is white noise (``noise_std_deg``) plus a drift that grows
with time: a constant bias rate (``bias_deg_per_s``) and a seeded random walk whose spread
grows as ``drift_deg_per_sqrt_s`` times the square root of the time. The raw reading is a
signed 16-bit count of centidegrees.

>>> HeadingConfig(kind="heading").converter(None)((-9000,))  # type: ignore[arg-type]
-90.0
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Literal

from pydantic import Field

from subsume.schema.sensor import Converter, SensorConfig, SensorView, SimWorld, WireFormat

if TYPE_CHECKING:
    from subsume.schema.robot import BodyConfig

__all__ = ["HeadingConfig", "HeadingModel", "wrap_deg"]


def wrap_deg(angle_deg: float) -> float:
    """``angle_deg`` folded into [-180, 180).

    >>> wrap_deg(190.0), wrap_deg(-180.0), wrap_deg(180.0)
    (-170.0, -180.0, -180.0)
    """
    return (angle_deg + 180.0) % 360.0 - 180.0


class HeadingConfig(SensorConfig):
    """A compass or IMU: the body's yaw in degrees, with noise and slow drift."""

    kind: Literal["heading"]
    reference: Literal["arena", "start"] = Field(
        "arena", description="arena: from the +x axis (a compass); start: from the start heading"
    )
    noise_std_deg: float = Field(0.5, ge=0, le=180, description="white noise on each reading")
    bias_deg_per_s: float = Field(0.0, ge=-10, le=10, description="constant drift rate")
    drift_deg_per_sqrt_s: float = Field(
        0.05, ge=0, le=10, description="random-walk drift: its spread after t s is this * sqrt(t)"
    )

    def initial_value(self) -> float:
        return 0.0

    def converter(self, body: BodyConfig) -> Converter:
        return _centidegrees

    def check_value(self, value: Any) -> str | None:
        if isinstance(value, float) and -180.0 <= value < 180.0:
            return None
        return "a float within [-180, 180)"

    def wire(self) -> WireFormat:
        return WireFormat("i16", 1, "cdeg", 0.01)

    def view(self, body_radius_m: float) -> SensorView:
        return SensorView(unit="deg")

    def sim_model(self, name: str, world: SimWorld) -> HeadingModel:
        return HeadingModel(self, world, name)


def _centidegrees(raw: tuple[int, ...]) -> float:
    return wrap_deg(raw[0] / 100.0)


class HeadingModel:
    """The compass's simulator model: centidegrees of the true yaw plus noise and drift."""

    def __init__(self, cfg: HeadingConfig, world: SimWorld, name: str = "heading") -> None:
        self._world = world
        self._state = world.state
        self._zero_deg = math.degrees(world.state.heading_rad) if cfg.reference == "start" else 0.0
        self._noise = world.noise(f"sensor:{name}")
        self._walk = world.noise(f"sensor:{name}:drift")
        self._noise_std = cfg.noise_std_deg
        self._bias = cfg.bias_deg_per_s
        self._walk_std = cfg.drift_deg_per_sqrt_s
        self._walk_deg = 0.0
        self._walk_t = world.time_s

    def drift_deg(self) -> float:
        """The drift so far: the bias times the time plus the random walk up to now."""
        now = self._world.time_s
        dt = now - self._walk_t
        if dt > 0.0:
            self._walk_deg += self._walk_std * math.sqrt(dt) * self._walk.take()
            self._walk_t = now
        return self._bias * now + self._walk_deg

    def true_deg(self) -> float:
        """The noise-free yaw in the sensor's reference, degrees in [-180, 180)."""
        return wrap_deg(math.degrees(self._state.heading_rad) - self._zero_deg)

    def read(self) -> tuple[int, ...]:
        """Signed centidegrees in [-18000, 18000)."""
        deg = self.true_deg() + self.drift_deg() + self._noise_std * self._noise.take()
        raw = round(wrap_deg(deg) * 100.0)
        return (raw - 36000 if raw >= 18000 else raw,)
