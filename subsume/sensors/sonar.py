"""The ``sonar`` sensor kind: ultrasonic rangefinders that hear the nearest echo in a cone.

Each element (a transducer) sends a ping along its axis and hears the first echo from
anywhere in a cone ``cone_deg`` wide: the simulator casts ``rays`` rays spread evenly across
the cone, ``max_m`` long, and keeps the nearest hit of an obstacle at least
``mount_height_m`` tall. The raw reading is the echo's round-trip time in microseconds (what
an HC-SR04-like part's echo pulse measures); with no echo it is the time for ``max_m``, so
the value reads ``max_m``. Nearer than ``min_m`` (the part's blind zone) reads ``min_m``.

>>> cfg = SonarConfig(kind="sonar")
>>> round(cfg.converter(None)((1166,))[0], 3)  # type: ignore[arg-type]
0.2
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Literal

from pydantic import Field, model_validator

from subsume.schema.sensor import (
    Converter,
    RowSensorConfig,
    SensorView,
    SimWorld,
    WireFormat,
    floats_check,
)

if TYPE_CHECKING:
    from subsume.schema.robot import BodyConfig

__all__ = ["SonarConfig", "SonarModel"]

#: The u16 echo time caps the reach: 65535 us of round trip is about 11 m at 343 m/s.
_MAX_ECHO_US = 65535


class SonarConfig(RowSensorConfig):
    """Ultrasonic rangefinders, each reporting the nearest echo within its cone, metres."""

    kind: Literal["sonar"]
    rate_hz: float = Field(
        15.0, gt=0, le=1000, description="pings per second (echoes must die down between)"
    )
    count: int = Field(1, ge=1, le=16, description="how many transducers")
    angles_deg: list[float] = Field(
        default_factory=lambda: [0.0],
        description="where each transducer points, relative to the heading, degrees (+ = left)",
    )
    cone_deg: float = Field(30.0, ge=0, le=180, description="full width of each beam, degrees")
    rays: int = Field(
        7, ge=1, le=64, description="rays the simulator casts across each cone (1: its axis)"
    )
    min_m: float = Field(0.03, gt=0, le=10, description="blind zone: nearer reads this, metres")
    max_m: float = Field(3.0, gt=0, le=10, description="no echo nearer than this reads this")
    mount_height_m: float = Field(
        0.10, gt=0, le=10, description="height of the transducers; only obstacles this tall echo"
    )
    noise_std_m: float = Field(0.005, ge=0, le=1, description="noise on an echo's distance")
    speed_of_sound_m_s: float = Field(343.0, gt=0, le=2000, description="in air at about 20 C")

    @model_validator(mode="after")
    def _consistent(self) -> SonarConfig:
        if self.min_m >= self.max_m:
            raise ValueError(f"min_m ({self.min_m:g}) must be below max_m ({self.max_m:g})")
        if self.no_echo_us() > _MAX_ECHO_US:
            raise ValueError(
                f"max_m ({self.max_m:g}) is beyond what a 16-bit echo time in microseconds"
                f" carries at {self.speed_of_sound_m_s:g} m/s; lower max_m"
            )
        return self

    def echo_us(self, distance_m: float) -> int:
        """The round-trip echo time, microseconds, of an obstacle ``distance_m`` away."""
        return round(2.0 * distance_m / self.speed_of_sound_m_s * 1e6)

    def no_echo_us(self) -> int:
        """The reading with no echo in range: rounded up, so that it converts to ``max_m``."""
        return math.ceil(2.0 * self.max_m / self.speed_of_sound_m_s * 1e6)

    def initial_value(self) -> tuple[float, ...]:
        return (self.max_m,) * self.count

    def converter(self, body: BodyConfig) -> Converter:
        m_per_us = 0.5e-6 * self.speed_of_sound_m_s
        lo, hi = self.min_m, self.max_m

        def sonar(raws: tuple[int, ...]) -> tuple[float, ...]:
            out = []
            for raw in raws:
                d = raw * m_per_us
                out.append(lo if d < lo else hi if d > hi else d)
            return tuple(out)

        return sonar

    def check_value(self, value: Any) -> str | None:
        return floats_check(value, self.count, self.min_m, self.max_m)

    def wire(self) -> WireFormat:
        return WireFormat("u16", self.count, "us", 0.5e-6 * self.speed_of_sound_m_s)

    def view(self, body_radius_m: float) -> SensorView:
        return SensorView(
            bar=(0.0, self.max_m),
            rays=(self.max_m,) * self.count,
            unit="m",
            poses=tuple(self.element_poses(body_radius_m)),
        )

    def sim_model(self, name: str, world: SimWorld) -> SonarModel:
        return SonarModel(self, world, name)


class SonarModel:
    """The sonar's simulator model: echo times in microseconds, one per transducer."""

    def __init__(self, cfg: SonarConfig, world: SimWorld, name: str = "sonar") -> None:
        half = 0.5 * math.radians(cfg.cone_deg)
        if cfg.rays == 1:
            offsets = [0.0]
        else:
            offsets = [-half + 2.0 * half * i / (cfg.rays - 1) for i in range(cfg.rays)]
        # Per element: its mount point and the unit vectors of its rays, in the body frame.
        self._elements = [
            (
                p.x_m,
                p.y_m,
                [(math.cos(p.heading_rad + o), math.sin(p.heading_rad + o)) for o in offsets],
            )
            for p in cfg.element_poses(world.body_radius_m)
        ]
        self._cast = world.ray_caster(cfg.mount_height_m)
        self._state = world.state
        self._noise = world.noise(f"sensor:{name}")
        self._noise_std = cfg.noise_std_m
        self._cfg = cfg
        self._max_m = cfg.max_m
        self._no_echo = cfg.no_echo_us()

    def distances(self) -> list[float | None]:
        """True distance to the nearest echo in each element's cone, None when out of range."""
        s = self._state
        x, y, ch, sh = s.x_m, s.y_m, s.cos_h, s.sin_h
        reach, cast = self._max_m, self._cast
        out: list[float | None] = []
        for mx, my, rays in self._elements:
            sx = x + ch * mx - sh * my
            sy = y + sh * mx + ch * my
            nearest = 1.0
            for ca, sa in rays:
                ux = ch * ca - sh * sa
                uy = sh * ca + ch * sa
                alpha = cast(sx, sy, sx + reach * ux, sy + reach * uy)
                if alpha < nearest:
                    nearest = alpha
            out.append(None if nearest >= 1.0 else nearest * reach)
        return out

    def read(self) -> tuple[int, ...]:
        """Echo times, microseconds: the nearest echo's (with noise), or ``max_m``'s if none."""
        cfg, std, no_echo = self._cfg, self._noise_std, self._no_echo
        distances = self.distances()
        noise = self._noise.take_many(len(distances))
        out: list[int] = []
        for d, z in zip(distances, noise, strict=True):
            if d is None:
                out.append(no_echo)
                continue
            d += std * z
            out.append(no_echo if d >= self._max_m else cfg.echo_us(max(d, 0.0)))
        return tuple(out)
