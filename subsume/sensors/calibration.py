"""Calibrations shared by sensor kinds: raw counts to the units behaviours use.

>>> round(SharpIrCalibration().converter()((300,))[0], 2)
0.2
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Annotated, Literal

from pydantic import Field, model_validator

from subsume.schema.base import StrictModel

__all__ = ["Calibration", "LinearCalibration", "SharpIrCalibration"]


class LinearCalibration(StrictModel):
    """``value = raw * scale + offset``: the default for light sensors (raw ADC counts)."""

    kind: Literal["linear"] = "linear"
    scale: float = Field(1.0 / 1023.0, ge=-1e6, le=1e6, description="units per raw count")
    offset: float = Field(0.0, ge=-1e6, le=1e6, description="units at raw 0")

    def converter(self) -> Callable[[tuple[int, ...]], tuple[float, ...]]:
        scale, offset = self.scale, self.offset

        def linear(raws: tuple[int, ...]) -> tuple[float, ...]:
            return tuple([raw * scale + offset for raw in raws])

        return linear


class SharpIrCalibration(StrictModel):
    """Sharp GP2D12-style inverse curve: ``distance_m = k_vm / (volts - v0_v) - b_m``.

    Readings outside ``[min_m, max_m]`` are clamped; a voltage at or below ``v0_v`` reads
    ``max_m`` (nothing in range).
    """

    kind: Literal["sharp_ir"] = "sharp_ir"
    volts_per_count: float = Field(
        5.0 / 1023.0, gt=0, le=100, description="ADC volts per raw count"
    )
    k_vm: float = Field(0.2786, gt=0, le=1000, description="curve constant, volt-metres")
    v0_v: float = Field(0.1, ge=-100, le=100, description="voltage offset of the curve, volts")
    b_m: float = Field(0.0042, ge=-100, le=100, description="distance offset of the curve, metres")
    min_m: float = Field(0.10, ge=0.001, le=100, description="shortest distance reported, metres")
    max_m: float = Field(0.80, gt=0, le=100, description="longest distance reported, metres")

    @model_validator(mode="after")
    def _range_is_ordered(self) -> SharpIrCalibration:
        if self.min_m >= self.max_m:
            raise ValueError(f"min_m ({self.min_m:g}) must be below max_m ({self.max_m:g})")
        return self

    def converter(self) -> Callable[[tuple[int, ...]], tuple[float, ...]]:
        per_count, k, v0, b = self.volts_per_count, self.k_vm, self.v0_v, self.b_m
        lo, hi = self.min_m, self.max_m

        def sharp_ir(raws: tuple[int, ...]) -> tuple[float, ...]:
            out = []
            for raw in raws:
                volts = raw * per_count
                if volts <= v0:
                    out.append(hi)
                    continue
                d = k / (volts - v0) - b
                out.append(lo if d < lo else hi if d > hi else d)
            return tuple(out)

        return sharp_ir


Calibration = Annotated[LinearCalibration | SharpIrCalibration, Field(discriminator="kind")]
