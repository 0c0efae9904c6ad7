"""The simulator's sensor services: the body's state, lamps, noise, rays, the floor, contacts.

Each sensor kind's model lives with its kind (``subsume/sensors/<kind>.py``) and turns the
body's pose (kept in a shared :class:`BodyState`) into the raw numbers the hardware sends;
:class:`SensorServices` is what it reads them through (the ``SimWorld`` protocol of
:mod:`subsume.schema.sensor`). Noise comes from a per-sensor seeded stream.

The hot paths use plain floats and ``math``: for four values, numpy's per-call overhead is
larger than the arithmetic. Rays go through ``_chipmunk.RayCaster``, which skips the result
objects pymunk builds for every query.
"""

from __future__ import annotations

import itertools
import math
import zlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import pymunk

    from subsume.backends.sim._chipmunk import RayCaster
    from subsume.backends.sim.arena import ArenaSpace
    from subsume.schema.sensor import SensorConfig, SimSensor

#: A sensor's ``read``: the raw reading the hardware would send, now.
Reader = Callable[[], tuple[int, ...]]

#: Height of the light sensors above the floor; the bulbs are higher.
LIGHT_SENSOR_HEIGHT_M = 0.08
#: A bulb is not a point: this keeps the intensity finite right next to it.
BULB_SIZE_M2 = 0.01
#: Chosen so that a power-1 bulb 0.3 m straight ahead of a sensor reads about 1.0 over the
#: default ambient of 0.15, and one 2 m away still reads about 0.027 above ambient.
LAMP_GAIN_M2 = 0.11


def derive_rng(seed: int, name: str) -> np.random.Generator:
    """An independent generator for ``name``: the same seed and name give the same stream."""
    return np.random.default_rng([seed & 0xFFFF_FFFF_FFFF_FFFF, zlib.crc32(name.encode())])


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


def _shadow_test(
    rays: RayCaster,
    lamp_xy: tuple[float, float],
    shape_filter: pymunk.ShapeFilter,
    base: pymunk.Shape,
) -> Callable[[float, float], bool]:
    """Whether the line from a point to the bulb meets a tall shape other than its own base."""
    first = rays.first
    own_base = rays.handle(base)

    def shadowed(x: float, y: float) -> bool:
        _, hit = first((x, y), lamp_xy, shape_filter)
        return hit is not None and hit != own_base

    return shadowed


class SensorServices:
    """What the sensor models of one world read it through, and the models themselves.

    ``clock`` gives the simulated time and ``contact_angles`` the body's contacts relative to
    a heading (:meth:`subsume.backends.sim.contacts.Contacts.angles`); the rest comes from the
    built arena and the shared body state.
    """

    def __init__(
        self,
        built: ArenaSpace,
        state: BodyState,
        sensors: Mapping[str, SensorConfig],
        seed: int,
        clock: Callable[[], float],
        contact_angles: Callable[[float], list[float]],
    ) -> None:
        from subsume.backends.sim._chipmunk import RayCaster

        arena = built.arena
        self._state = state
        self._seed = seed
        self._clock = clock
        self._contact_angles = contact_angles
        self._tall_filter = built.tall_filter
        self._body_radius_m = built.body_config.radius_m
        self._ambient = arena.ambient
        self._floor = Floor(
            arena.floor_reflectance,
            [(list(t.points_m), t.width_m, t.reflectance) for t in arena.tape],
        )
        self._rays = rays = RayCaster(built.space)
        self._casters: dict[float, Callable[[float, float, float, float], float]] = {}
        lamps = []
        for i, (lamp, (x, y)) in enumerate(zip(arena.lamps, built.lamp_xy, strict=True)):
            rise = lamp.height_m - LIGHT_SENSOR_HEIGHT_M
            # Only buckets and other shapes taller than the bulb cast a shadow.
            shadow_filter = built.tall_filter(lamp.height_m) if arena.shadows else None
            lamps.append(
                LampGeometry(
                    x_m=x,
                    y_m=y,
                    gain_m2=lamp.power * LAMP_GAIN_M2,
                    d0_m2=rise * rise + BULB_SIZE_M2,
                    shadowed=None
                    if shadow_filter is None
                    else _shadow_test(rays, (x, y), shadow_filter, built.lamp_bases[i]),
                )
            )
        self._lamp_geometry = tuple(lamps)
        #: Each sensor's model, by name, built once its services are all in place.
        self.models: dict[str, SimSensor] = {
            name: cfg.sim_model(name, self) for name, cfg in sensors.items()
        }
        #: Each sensor's ``read``, bound once.
        self.readers: dict[str, Reader] = {name: m.read for name, m in self.models.items()}

    # The SimWorld protocol of subsume.schema.sensor -------------------------------------------

    @property
    def state(self) -> BodyState:
        return self._state

    @property
    def body_radius_m(self) -> float:
        return self._body_radius_m

    @property
    def time_s(self) -> float:
        return self._clock()

    @property
    def ambient(self) -> float:
        return self._ambient

    @property
    def lamps(self) -> Sequence[LampGeometry]:
        return self._lamp_geometry

    def rng(self, name: str) -> np.random.Generator:
        return derive_rng(self._seed, name)

    def noise(self, name: str) -> NormalStream:
        return NormalStream(self.rng(name))

    def ray_caster(self, min_height_m: float) -> Callable[[float, float, float, float], float]:
        cast = self._casters.get(min_height_m)
        if cast is None:
            shape_filter = self._tall_filter(min_height_m)
            first = self._rays.first
            if shape_filter is None:

                def cast(x0: float, y0: float, x1: float, y1: float) -> float:
                    return 1.0

            else:

                def cast(x0: float, y0: float, x1: float, y1: float) -> float:
                    return first((x0, y0), (x1, y1), shape_filter)[0]

            self._casters[min_height_m] = cast
        return cast

    def ray(
        self, start: tuple[float, float], end: tuple[float, float], min_height_m: float
    ) -> float | None:
        alpha = self.ray_caster(min_height_m)(*start, *end)
        return None if alpha >= 1.0 else alpha * math.dist(start, end)

    def contact_angles(self) -> list[float]:
        return self._contact_angles(self._state.heading_rad)

    def floor_reflectance(self, x_m: float, y_m: float) -> float:
        return self._floor.reflectance(x_m, y_m)
