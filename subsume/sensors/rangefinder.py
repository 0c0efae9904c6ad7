"""The ``rangefinder`` sensor kind: Sharp GP2D12-like infrared rangefinders.

Each element casts one ray along its axis from its mount, ``calibration.max_m`` long, and
sees only obstacles at least ``mount_height_m`` tall. The output voltage follows the part's
inverse curve (:func:`gp2d12_volts`), folding back towards 0 V nearer than ``min_m``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, ClassVar, Literal

from pydantic import Field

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
from subsume.sensors.calibration import SharpIrCalibration

if TYPE_CHECKING:
    from subsume.schema.robot import BodyConfig

__all__ = ["RangefinderConfig", "RangefinderModel", "gp2d12_volts"]


class RangefinderConfig(RowSensorConfig):
    """Sharp GP2D12-like infrared rangefinders mounted on the front."""

    kind: Literal["rangefinder"]
    count: int = Field(2, ge=1, le=16)
    angles_deg: list[Degrees] = Field(
        default_factory=lambda: [20.0, -20.0],
        description="where each sensor points, relative to the heading, degrees (+ = left)",
    )
    mount_height_m: float = Field(
        0.30, gt=0, le=10, description="height of the sensors; only obstacles this tall are seen"
    )
    noise_std_v: float = Field(0.02, ge=0, le=5, description="output noise, volts")
    calibration: SharpIrCalibration = Field(default_factory=SharpIrCalibration)

    board_input: ClassVar[BoardInput | None] = "analog"

    def initial_value(self) -> tuple[float, ...]:
        return (self.calibration.max_m,) * self.count

    def converter(self, body: BodyConfig) -> Converter:
        return self.calibration.converter()

    def check_value(self, value: Any) -> str | None:
        cal = self.calibration
        return floats_check(value, self.count, cal.min_m, cal.max_m)

    def wire(self) -> WireFormat:
        return WireFormat("u16", self.count, "adc", self.calibration.volts_per_count)

    def view(self, body_radius_m: float) -> SensorView:
        cal = self.calibration
        return SensorView(
            bar=(0.0, cal.max_m),
            rays=(cal.max_m,) * self.count,
            unit="m",
            poses=tuple(self.element_poses(body_radius_m)),
        )

    def sim_model(self, name: str, world: SimWorld) -> RangefinderModel:
        return RangefinderModel(self, world, name)


def gp2d12_volts(distance_m: float | None, cal: SharpIrCalibration) -> float:
    """Output voltage of a Sharp GP2D12-like rangefinder for an object at ``distance_m``.

    From ``min_m`` to ``max_m`` this is the exact inverse of ``cal``'s curve. Nearer than
    ``min_m`` the real part's output folds back towards 0 V, so a very close object reads
    like a farther one; beyond ``max_m`` (or with nothing in view, ``None``) it stays at the
    curve's value at ``max_m``.
    """
    if distance_m is None or distance_m >= cal.max_m:
        return cal.k_vm / (cal.max_m + cal.b_m) + cal.v0_v
    if distance_m >= cal.min_m:
        return cal.k_vm / (distance_m + cal.b_m) + cal.v0_v
    peak = cal.k_vm / (cal.min_m + cal.b_m) + cal.v0_v
    return peak * max(distance_m, 0.0) / cal.min_m


class RangefinderModel:
    """The rangefinders' simulator model: raw 10-bit ADC counts, one per element."""

    def __init__(self, cfg: RangefinderConfig, world: SimWorld, name: str = "range") -> None:
        self._to_counts = to_counts
        cal = cfg.calibration
        self._elements = [
            (p.x_m, p.y_m, math.cos(p.heading_rad), math.sin(p.heading_rad))
            for p in cfg.element_poses(world.body_radius_m)
        ]
        self._cast = world.ray_caster(cfg.mount_height_m)
        self._state = world.state
        self._noise = world.noise(f"sensor:{name}")
        self._noise_std = cfg.noise_std_v
        self._cal = cal
        self._range_m = cal.max_m
        self._inv_vpc = 1.0 / cal.volts_per_count
        # The curve's constants, unpacked once for the per-reading loop.
        self._k, self._b, self._v0 = cal.k_vm, cal.b_m, cal.v0_v
        self._floor_v = gp2d12_volts(None, cal)
        self._peak_per_m = gp2d12_volts(cal.min_m, cal) / cal.min_m

    def distances(self) -> list[float | None]:
        """True distance from each sensor to the nearest tall shape on its axis, if in range."""
        s = self._state
        x, y, ch, sh = s.x_m, s.y_m, s.cos_h, s.sin_h
        reach, cast = self._range_m, self._cast
        out: list[float | None] = []
        for mx, my, ca, sa in self._elements:
            ux = ch * ca - sh * sa
            uy = sh * ca + ch * sa
            sx = x + ch * mx - sh * my
            sy = y + sh * mx + ch * my
            alpha = cast(sx, sy, sx + reach * ux, sy + reach * uy)
            out.append(None if alpha >= 1.0 else alpha * reach)
        return out

    def volts(self) -> list[float]:
        """Noise-free output voltages, one per sensor: :func:`gp2d12_volts` of the distances."""
        k, b, v0, min_m = self._k, self._b, self._v0, self._cal.min_m
        floor_v, peak_per_m = self._floor_v, self._peak_per_m
        out: list[float] = []
        for d in self.distances():
            if d is None:
                out.append(floor_v)
            elif d >= min_m:
                out.append(k / (d + b) + v0)
            else:
                out.append(peak_per_m * d)
        return out

    def read(self) -> tuple[int, ...]:
        """Raw ADC counts, one per sensor."""
        return self._to_counts(self.volts(), self._noise, self._noise_std, 0.0, self._inv_vpc)
