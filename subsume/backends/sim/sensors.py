"""Models of robot4's sensors, reading the simulated world the way the real parts would.

Each model turns the body's pose (kept in a shared :class:`BodyState`) into the raw numbers
the hardware sends: 10-bit ADC counts for the light sensors and rangefinders, a tick count for
the passive-wheel encoder, two switch states for a bumper. Noise comes from a per-sensor seeded
stream.

The hot paths use plain floats and ``math``: for four values, numpy's per-call overhead is
larger than the arithmetic. Rays go through :class:`RayCaster`, which skips the result
objects pymunk builds for every query.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pymunk

from subsume.config.robot import (
    BumpSensorConfig,
    LightSensorConfig,
    RangefinderConfig,
    SharpIrCalibration,
    WheelEncoderConfig,
)

try:
    # pymunk's own cffi binding: the very C calls its wrappers make, minus the wrapper objects.
    from pymunk._chipmunk_cffi import ffi as _ffi
    from pymunk._chipmunk_cffi import lib as _lib
except ImportError:  # pragma: no cover - a pymunk without it gets the public API
    _ffi = _lib = None

#: Highest count of the 10-bit ADCs.
ADC_MAX = 1023
#: Height of the light sensors above the floor; the bulbs are higher.
LIGHT_SENSOR_HEIGHT_M = 0.08
#: A bulb is not a point: this keeps the intensity finite right next to it.
BULB_SIZE_M2 = 0.01
#: Chosen so that a power-1 bulb 0.3 m straight ahead of a sensor reads about 1.0 over the
#: default ambient of 0.15, and one 2 m away still reads about 0.027 above ambient.
LAMP_GAIN_M2 = 0.11


class BodyState:
    """The robot's pose and odometry after the latest physics step, shared with the sensors."""

    __slots__ = ("cos_h", "heading_rad", "lit_lamp", "sin_h", "travel_m", "x_m", "y_m")

    def __init__(self, x_m: float, y_m: float, heading_rad: float) -> None:
        self.x_m = x_m
        self.y_m = y_m
        self.heading_rad = heading_rad
        self.cos_h = math.cos(heading_rad)
        self.sin_h = math.sin(heading_rad)
        #: Signed distance the body has really moved along its heading (the passive wheel).
        self.travel_m = 0.0
        self.lit_lamp: int | None = None


@dataclass(frozen=True, slots=True)
class LampGeometry:
    """What the light model needs of one lamp, computed once."""

    x_m: float
    y_m: float
    #: ``power * LAMP_GAIN_M2``.
    gain_m2: float
    #: Squared height of the bulb over the sensors, plus the bulb's size.
    d0_m2: float
    #: Selects the shapes tall enough to shadow this bulb; None when there are none.
    shadow_filter: pymunk.ShapeFilter | None
    #: The lamp's own base, as a :meth:`RayCaster.handle`: the shadow ray may end in it.
    base: object


class NormalStream:
    """Standard normal draws from a seeded generator, drawn in batches for speed.

    Pulling numbers one by one from a ``numpy.random.Generator`` costs about a microsecond
    each; a batch turned into a list costs a few nanoseconds per number and gives the same
    sequence for the same seed.
    """

    __slots__ = ("_batch", "_buffer", "_index", "_rng")

    def __init__(self, rng: np.random.Generator, batch: int = 1024) -> None:
        self._rng = rng
        self._batch = batch
        self._buffer: list[float] = []
        self._index = 0

    def take(self) -> float:
        return self.take_many(1)[0]

    def take_many(self, count: int) -> list[float]:
        """The next ``count`` draws."""
        start = self._index
        end = start + count
        if end > len(self._buffer):
            self._buffer = (
                self._buffer[start:] + self._rng.standard_normal(max(self._batch, count)).tolist()
            )
            start, end = 0, count
        self._index = end
        return self._buffer[start:end]


class RayCaster:
    """The first shape a segment meets, like ``Space.segment_query_first`` but about four times
    faster: pymunk builds a ``SegmentQueryInfo``, two ``Vec2d`` and looks the shape up on every
    query; a sensor only needs how far along the hit is and, for shadows, which shape it was.

    ``fast=False`` (or a pymunk without its cffi module) uses the public API instead.
    """

    def __init__(self, space: pymunk.Space, fast: bool = True) -> None:
        self._space = space
        cp_space = getattr(space, "_space", None)
        self._fast = fast and _lib is not None and cp_space is not None
        if self._fast:
            assert _ffi is not None and _lib is not None
            self._cp_space: Any = cp_space
            self._cp_query: Any = _lib.cpSpaceSegmentQueryFirst
            self._info: Any = _ffi.new("cpSegmentQueryInfo *")
            self._null: Any = _ffi.NULL

    def handle(self, shape: pymunk.Shape) -> object:
        """What :meth:`first` returns for ``shape``, to compare hits against."""
        return getattr(shape, "_shape", shape) if self._fast else shape

    def first(
        self,
        start: tuple[float, float],
        end: tuple[float, float],
        shape_filter: pymunk.ShapeFilter,
    ) -> tuple[float, object | None]:
        """``(alpha, shape handle)`` of the first hit, alpha in [0, 1]; ``(1.0, None)`` if none."""
        if self._fast:
            info = self._info
            hit = self._cp_query(self._cp_space, start, end, 0.0, shape_filter, info)
            if hit == self._null:
                return (1.0, None)
            return (info.alpha, hit)
        result = self._space.segment_query_first(start, end, 0.0, shape_filter)
        if result is None:
            return (1.0, None)
        return (result.alpha, result.shape)


def directional_response(off_axis_rad: float, half_width_rad: float) -> float:
    """A cosine lobe: 1 on the sensor's axis, falling to 0 at ``half_width_rad`` off it."""
    if off_axis_rad >= half_width_rad:
        return 0.0
    return math.cos(off_axis_rad * (0.5 * math.pi / half_width_rad))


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


def _to_counts(
    values: list[float], noise: NormalStream, std: float, offset: float, gain: float
) -> tuple[int, ...]:
    """``round((value + noise - offset) * gain)`` for each value, clamped to the ADC's range.

    One loop with the clamping inline: per-value helper calls would cost as much as the rest
    of a reading.
    """
    counts: list[int] = []
    for value, z in zip(values, noise.take_many(len(values)), strict=True):
        count = round((value + std * z - offset) * gain)
        if count < 0:
            count = 0
        elif count > ADC_MAX:
            count = ADC_MAX
        counts.append(count)
    return tuple(counts)


class LightSensorModel:
    """A row of photo sensors at the front edge of the body, each pointing outward.

    Intensity is ambient plus, for the lit lamp, ``gain * lobe(off-axis) / (r² + d0²)``
    (inverse-square over the horizontal distance ``r``). A bucket taller than the bulb on the
    line from the body's centre to the lamp puts every sensor in its shadow: one ray per
    reading rather than one per sensor, since a bucket's shadow edge is seldom narrower than
    the body. The value gets Gaussian noise and goes through the inverse of the sensor's
    linear calibration.
    """

    def __init__(
        self,
        cfg: LightSensorConfig,
        body_radius_m: float,
        lamps: Sequence[LampGeometry],
        ambient: float,
        state: BodyState,
        rays: RayCaster,
        rng: np.random.Generator,
    ) -> None:
        if cfg.calibration.scale == 0:
            raise ValueError("a light sensor's calibration scale must not be 0")
        self._axes = [
            (math.cos(math.radians(a)), math.sin(math.radians(a))) for a in cfg.angles_deg
        ]
        self._radius = body_radius_m
        self._lamps = tuple(lamps)
        self._ambient = ambient
        self._state = state
        self._rays = rays
        self._noise = NormalStream(rng)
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
            return [ambient] * len(self._axes)
        lamp = self._lamps[lit]
        x, y = s.x_m, s.y_m
        lx, ly = lamp.x_m, lamp.y_m
        if lamp.shadow_filter is not None:
            _, hit = self._rays.first((x, y), (lx, ly), lamp.shadow_filter)
            if hit is not None and hit != lamp.base:
                return [ambient] * len(self._axes)
        ch, sh = s.cos_h, s.sin_h
        radius, half_width, lobe = self._radius, self._half_width, self._lobe
        gain, d0 = lamp.gain_m2, lamp.d0_m2
        acos, cos, sqrt = math.acos, math.cos, math.sqrt
        out: list[float] = []
        for ca, sa in self._axes:
            ux = ch * ca - sh * sa
            uy = sh * ca + ch * sa
            dx = lx - (x + radius * ux)
            dy = ly - (y + radius * uy)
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
        return _to_counts(
            self.intensities(), self._noise, self._noise_std, self._offset, self._inv_scale
        )


class RangefinderModel:
    """Sharp GP2D12-like infrared rangefinders at the front edge, seeing only tall shapes.

    Each casts one ray along its axis, ``calibration.max_m`` long: the output is flat beyond
    that anyway (see :func:`gp2d12_volts`).
    """

    def __init__(
        self,
        cfg: RangefinderConfig,
        body_radius_m: float,
        shape_filter: pymunk.ShapeFilter,
        state: BodyState,
        rays: RayCaster,
        rng: np.random.Generator,
    ) -> None:
        cal = cfg.calibration
        if cal.min_m >= cal.max_m:
            raise ValueError("a rangefinder's calibration needs min_m below max_m")
        self._axes = [
            (math.cos(math.radians(a)), math.sin(math.radians(a))) for a in cfg.angles_deg
        ]
        self._radius = body_radius_m
        self._filter = shape_filter
        self._state = state
        self._rays = rays
        self._noise = NormalStream(rng)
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
        radius, reach = self._radius, self._range_m
        first, shape_filter = self._rays.first, self._filter
        out: list[float | None] = []
        for ca, sa in self._axes:
            ux = ch * ca - sh * sa
            uy = sh * ca + ch * sa
            sx = x + radius * ux
            sy = y + radius * uy
            alpha, hit = first((sx, sy), (sx + reach * ux, sy + reach * uy), shape_filter)
            out.append(None if hit is None else alpha * reach)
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
        return _to_counts(self.volts(), self._noise, self._noise_std, 0.0, self._inv_vpc)


class WheelEncoderModel:
    """The passive wheel's encoder: ticks of the body's real travel, negative going back."""

    def __init__(self, cfg: WheelEncoderConfig, state: BodyState) -> None:
        self._ticks_per_m = cfg.ticks_per_m
        self._state = state

    def read(self) -> tuple[int, ...]:
        return (math.floor(self._state.travel_m * self._ticks_per_m),)


class BumpSensorModel:
    """A front bumper's two switches, closed by the body's current pymunk contacts.

    Each contact's direction from the centre (the collision normal, since the body is a disc)
    is taken relative to the heading: within half of ``arc_deg`` to the left closes the left
    switch, to the right the right one, within ``both_within_deg`` of straight ahead both. A
    touch behind the bumper closes neither.
    """

    def __init__(
        self, cfg: BumpSensorConfig, body: pymunk.Body, shape: pymunk.Shape, state: BodyState
    ) -> None:
        self._body = body
        self._shape = shape
        self._state = state
        self._half_arc = math.radians(0.5 * cfg.arc_deg)
        self._both = math.radians(cfg.both_within_deg)

    def contact_angles(self) -> list[float]:
        """Direction of each current contact, radians from the heading (+ = left)."""
        angles: list[float] = []
        heading = self._state.heading_rad

        def visit(arbiter: pymunk.Arbiter) -> None:
            if not arbiter.contact_point_set.points:
                return
            nx, ny = arbiter.normal
            if arbiter.shapes[0] is not self._shape:
                nx, ny = -nx, -ny
            angles.append(math.remainder(math.atan2(ny, nx) - heading, math.tau))

        self._body.each_arbiter(visit)
        return angles

    def read(self) -> tuple[int, ...]:
        """``(left, right)``: 1 while that switch is pressed, else 0."""
        left = right = 0
        for angle in self.contact_angles():
            if abs(angle) > self._half_arc:
                continue
            if abs(angle) <= self._both:
                left = right = 1
            elif angle > 0.0:
                left = 1
            else:
                right = 1
        return (left, right)
