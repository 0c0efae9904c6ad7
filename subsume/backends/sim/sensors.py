"""What the simulator's sensor models share: the body's state, lamps, noise, rays, ADC counts.

Each sensor kind's model lives with its kind (``subsume/sensors/<kind>.py``) and turns the
body's pose (kept in a shared :class:`BodyState`) into the raw numbers the hardware sends.
Noise comes from a per-sensor seeded stream.

The hot paths use plain floats and ``math``: for four values, numpy's per-call overhead is
larger than the arithmetic. Rays go through ``_chipmunk.RayCaster``, which skips the result
objects pymunk builds for every query.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

#: Height of the light sensors above the floor; the bulbs are higher.
LIGHT_SENSOR_HEIGHT_M = 0.08
#: A bulb is not a point: this keeps the intensity finite right next to it.
BULB_SIZE_M2 = 0.01
#: Chosen so that a power-1 bulb 0.3 m straight ahead of a sensor reads about 1.0 over the
#: default ambient of 0.15, and one 2 m away still reads about 0.027 above ambient.
LAMP_GAIN_M2 = 0.11


class BodyState:
    """The robot's pose and odometry after the latest physics step, shared with the sensors."""

    __slots__ = (
        "cos_h",
        "heading_rad",
        "left_wheel_m",
        "lit_lamp",
        "right_wheel_m",
        "sin_h",
        "travel_m",
        "x_m",
        "y_m",
    )

    def __init__(self, x_m: float, y_m: float, heading_rad: float) -> None:
        self.x_m = x_m
        self.y_m = y_m
        self.heading_rad = heading_rad
        self.cos_h = math.cos(heading_rad)
        self.sin_h = math.sin(heading_rad)
        #: Signed distance the body has really moved along its heading (the passive wheel).
        self.travel_m = 0.0
        #: How far each powered wheel's surface has turned: what wheel encoders count,
        #: including the turning of a wheel that slips.
        self.left_wheel_m = 0.0
        self.right_wheel_m = 0.0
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
    #: Whether a point is in this bulb's shadow; None when nothing is tall enough to cast one.
    shadowed: Callable[[float, float], bool] | None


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


def directional_response(off_axis_rad: float, half_width_rad: float) -> float:
    """A cosine lobe: 1 on the sensor's axis, falling to 0 at ``half_width_rad`` off it."""
    if off_axis_rad >= half_width_rad:
        return 0.0
    return math.cos(off_axis_rad * (0.5 * math.pi / half_width_rad))


#: Width of the soft edge of a tape line as a downward sensor's spot crosses it, metres.
TAPE_EDGE_M = 0.004


class Floor:
    """The floor's reflectance: ``floor`` everywhere, darker along each tape polyline.

    A point within half a tape's width of its centre line reads the tape's reflectance; across
    the edge the reading blends over :data:`TAPE_EDGE_M`, as a sensor's spot of light would.
    """

    def __init__(
        self, floor: float, tapes: list[tuple[list[tuple[float, float]], float, float]]
    ) -> None:
        self._floor = floor
        # (ax, ay, dx, dy, 1/len², half width, reflectance, bounding box) per segment.
        self._segments: list[tuple[float, ...]] = []
        for points, width, reflectance in tapes:
            half = 0.5 * width
            for (ax, ay), (bx, by) in itertools.pairwise(points):
                dx, dy = bx - ax, by - ay
                length2 = dx * dx + dy * dy
                if length2 == 0.0:
                    continue
                pad = half + TAPE_EDGE_M
                self._segments.append(
                    (
                        ax,
                        ay,
                        dx,
                        dy,
                        1.0 / length2,
                        half,
                        reflectance,
                        min(ax, bx) - pad,
                        max(ax, bx) + pad,
                        min(ay, by) - pad,
                        max(ay, by) + pad,
                    )
                )

    def reflectance(self, x: float, y: float) -> float:
        """Reflectance at ``(x, y)``, 0 (black) to 1 (white)."""
        value = self._floor
        for ax, ay, dx, dy, inv2, half, tape, x0, x1, y0, y1 in self._segments:
            if x < x0 or x > x1 or y < y0 or y > y1:
                continue
            t = ((x - ax) * dx + (y - ay) * dy) * inv2
            t = 0.0 if t < 0.0 else 1.0 if t > 1.0 else t
            d = math.hypot(x - (ax + t * dx), y - (ay + t * dy))
            cover = (half - d) / TAPE_EDGE_M + 0.5
            if cover <= 0.0:
                continue
            if cover > 1.0:
                cover = 1.0
            shade = self._floor + (tape - self._floor) * cover
            if shade < value:
                value = shade
        return value
