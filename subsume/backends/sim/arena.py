"""The arena as a pymunk space: where this seed places everything, the static shapes, the body.

Every obstacle is a static shape in a collision category of its own height, so that a query
can ask for "at least this tall" (the rangefinders, the shadows); each knows its distance
function (how far a point is from its surface), which the contacts use to tell when the
robot has come clear of it. The robot is one dynamic circle; what moves it is
:mod:`subsume.backends.sim.drive`.

>>> from subsume.schema.arena import ArenaConfig, Lamp
>>> from subsume.schema.robot import BodyConfig
>>> built = ArenaSpace(ArenaConfig(name="demo", lamps=[Lamp(position_m=(2.5, 2.5))]),
...                    BodyConfig(), seed=1)
>>> len(built.space.shapes), built.lamp_xy
(6, [(2.5, 2.5)])
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pymunk

from subsume.backends.sim.sensors import derive_rng
from subsume.schema.arena import ArenaConfig, Obstacle, Rock, Wall
from subsume.schema.placed import (
    PlacedArena,
    PlacedBucket,
    PlacedLamp,
    PlacedRock,
    PlacedTape,
    PlacedWall,
)
from subsume.schema.robot import BodyConfig

__all__ = [
    "COLLISION_BUCKET",
    "COLLISION_LAMP",
    "COLLISION_ROBOT",
    "COLLISION_ROCK",
    "COLLISION_SLOP_M",
    "COLLISION_WALL",
    "WALL_THICKNESS_M",
    "ArenaSpace",
    "Gap",
]

#: Walls are boxes this thick outside the arena: far thicker than one step's travel.
WALL_THICKNESS_M = 0.5
#: Overlap chipmunk tolerates between touching shapes; its default (0.1) is meant for pixels.
COLLISION_SLOP_M = 0.0005
#: The robot's own shape category; every other category is one obstacle height.
_ROBOT_CATEGORY = 1
_MAX_HEIGHT_CLASSES = 31

#: Chipmunk collision types: the contacts module handles the robot meeting each of the others.
COLLISION_ROBOT = 1
COLLISION_BUCKET = 2
COLLISION_WALL = 3
COLLISION_ROCK = 4
COLLISION_LAMP = 5

#: Distance from a point ``(x, y)`` to an obstacle's surface (negative inside it).
Gap = Callable[[float, float], float]
Point = tuple[float, float]


def _gap_to_face(nx: float, ny: float, c: float) -> Gap:
    return lambda x, y: nx * x + ny * y + c


def _gap_to_shape(shape: pymunk.Shape) -> Gap:
    return lambda x, y: shape.point_query((x, y)).distance


def _gap_to_segment(a: Point, b: Point, half_thickness: float) -> Gap:
    return lambda x, y: _segment_distance(a, b, x, y) - half_thickness


def _segment_distance(a: Point, b: Point, x: float, y: float) -> float:
    """Distance from ``(x, y)`` to the segment from ``a`` to ``b``."""
    ax, ay = a
    dx, dy = b[0] - ax, b[1] - ay
    length2 = dx * dx + dy * dy
    t = 0.0 if length2 == 0.0 else max(0.0, min(1.0, ((x - ax) * dx + (y - ay) * dy) / length2))
    return math.hypot(x - (ax + t * dx), y - (ay + t * dy))


class ArenaSpace:
    """An arena file built for one seed: the pymunk space, its obstacles and the robot's body.

    Raises ValueError with a sentence when the robot does not fit (the start is too close to
    a wall or overlaps an obstacle for this body's radius), or the arena has more obstacle
    heights than chipmunk has categories.
    """

    def __init__(self, arena: ArenaConfig, body: BodyConfig, seed: int) -> None:
        self.arena = arena
        self.body_config = body
        heading = math.radians(arena.start.heading_deg)
        self.lamp_xy, self.bucket_xy, self.rock_xy, heading = self._place(
            derive_rng(seed, "arena"), heading
        )
        #: The start heading as placed (randomised per seed where the arena says so).
        self.start_heading = heading
        self._check_start_is_clear()

        self.space = space = pymunk.Space()
        space.gravity = (0.0, 0.0)
        space.collision_slop = COLLISION_SLOP_M

        heights = sorted(
            {arena.wall_height_m}
            | {lamp.base_height_m for lamp in arena.lamps}
            | {b.height_m for b in arena.buckets}
            | {r.height_m for r in arena.rocks}
            | {self._wall_height(w) for w in arena.walls}
        )
        if len(heights) > _MAX_HEIGHT_CLASSES:
            raise ValueError(
                f"the arena has {len(heights)} different obstacle heights; the simulator"
                f" tells at most {_MAX_HEIGHT_CLASSES} apart, so round some of them"
            )
        self._height_bits = {h: 1 << (i + 1) for i, h in enumerate(heights)}
        #: Each lamp base's, bucket's and rock's index in the arena file.
        self.shape_index: dict[pymunk.Shape, int] = {}
        #: Distance from a point to each obstacle's surface; pymunk's point_query builds a
        #: result object and costs ten times as much as these for circles and walls.
        self.gap_to: dict[pymunk.Shape, Gap] = {}
        #: Each wall's name in events: ``south`` ... ``east``, ``walls.N`` for interior ones.
        self.wall_names: dict[pymunk.Shape, str] = {}
        # The order shapes enter the space is the order chipmunk meets them: keep it.
        self._add_walls()
        self.lamp_bases = [
            self._add_circle(xy, lamp.base_radius_m, lamp.base_height_m, i, COLLISION_LAMP)
            for i, (lamp, xy) in enumerate(zip(arena.lamps, self.lamp_xy, strict=True))
        ]
        for i, (bucket, xy) in enumerate(zip(arena.buckets, self.bucket_xy, strict=True)):
            self._add_circle(xy, bucket.radius_m, bucket.height_m, i, COLLISION_BUCKET)
        for i, (rock, xy) in enumerate(zip(arena.rocks, self.rock_xy, strict=True)):
            self._add_rock(rock, xy, i)
        self.robot, self.robot_shape = self._add_robot(body, heading)

    def tall_filter(self, min_height_m: float) -> pymunk.ShapeFilter | None:
        """A query filter that hits only obstacles at least ``min_height_m`` tall (None: none)."""
        mask = 0
        for h, bit in self._height_bits.items():
            if h >= min_height_m:
                mask |= bit
        return pymunk.ShapeFilter(mask=mask) if mask else None

    def placed(self, lit_lamp: int | None) -> PlacedArena:
        """The arena as placed for this seed (see :mod:`subsume.schema.placed`)."""
        arena = self.arena
        width, height = arena.size_m
        corners = [(0.0, 0.0), (width, 0.0), (width, height), (0.0, height)]
        return PlacedArena(
            name=arena.name,
            size_m=(width, height),
            ambient=arena.ambient,
            reach_radius_m=arena.reach_radius_m,
            walls=(
                *(
                    PlacedWall(corners[i], corners[(i + 1) % 4], arena.wall_height_m)
                    for i in range(4)
                ),
                # Interior walls carry their thickness; the outer ones stand outside the floor.
                *(
                    PlacedWall(w.from_m, w.to_m, self._wall_height(w), w.thickness_m)
                    for w in arena.walls
                ),
            ),
            lamps=tuple(
                PlacedLamp(xy, lamp.base_radius_m, lamp.height_m, lamp.power)
                for lamp, xy in zip(arena.lamps, self.lamp_xy, strict=True)
            ),
            buckets=tuple(
                PlacedBucket(xy, b.radius_m, b.height_m)
                for b, xy in zip(arena.buckets, self.bucket_xy, strict=True)
            ),
            rocks=tuple(
                PlacedRock(
                    rock.shape,
                    xy,
                    rock.height_m,
                    radius_m=rock.radius_m if rock.size_m is None else None,
                    size_m=rock.size_m,
                    angle_deg=rock.angle_deg,
                )
                for rock, xy in zip(arena.rocks, self.rock_xy, strict=True)
            ),
            tape=tuple(PlacedTape(tuple(t.points_m), t.width_m) for t in arena.tape),
            start=(arena.start.x_m, arena.start.y_m, self.start_heading),
            lit_lamp=lit_lamp,
        )

    # Placing --------------------------------------------------------------------------------

    def _place(
        self, rng: np.random.Generator, heading: float
    ) -> tuple[list[Point], list[Point], list[Point], float]:
        arena = self.arena
        jitter = arena.randomise.positions_m
        width, height = arena.size_m
        sx, sy = arena.start.x_m, arena.start.y_m
        clearance = self.body_config.radius_m + 0.02

        def place(x: float, y: float, footprint: float) -> Point:
            if jitter == 0.0:
                return (x, y)
            # Always draw two numbers, so one item's fallback never shifts the next one's.
            dx, dy = rng.uniform(-jitter, jitter, 2).tolist()
            nx = min(max(x + dx, footprint), width - footprint)
            ny = min(max(y + dy, footprint), height - footprint)
            if math.hypot(nx - sx, ny - sy) < footprint + clearance:
                return (x, y)
            return (nx, ny)

        lamps = [place(*lamp.position_m, lamp.base_radius_m) for lamp in arena.lamps]
        buckets = [place(*b.position_m, b.footprint_radius_m()) for b in arena.buckets]
        rocks = [place(*r.position_m, r.footprint_radius_m()) for r in arena.rocks]
        if arena.randomise.start_heading:
            heading = float(rng.uniform(0.0, math.tau))
        return lamps, buckets, rocks, heading

    def _check_start_is_clear(self) -> None:
        arena = self.arena
        radius = self.body_config.radius_m
        sx, sy = arena.start.x_m, arena.start.y_m
        width, height = arena.size_m
        if not (radius <= sx <= width - radius and radius <= sy <= height - radius):
            raise ValueError(
                f"the start ({sx:g}, {sy:g}) is closer to a wall than the robot's radius"
                f" ({radius:g} m)"
            )
        solid: list[tuple[str, int, Point, Obstacle | None, float]] = [
            *(
                ("lamp", i, xy, None, lamp.base_radius_m)
                for i, (lamp, xy) in enumerate(zip(arena.lamps, self.lamp_xy, strict=True))
            ),
            *(
                ("bucket", i, xy, b, b.footprint_radius_m())
                for i, (b, xy) in enumerate(zip(arena.buckets, self.bucket_xy, strict=True))
            ),
            *(
                ("rock", i, xy, r, r.footprint_radius_m())
                for i, (r, xy) in enumerate(zip(arena.rocks, self.rock_xy, strict=True))
            ),
        ]
        for kind, i, (x, y), _, footprint in solid:
            if math.hypot(x - sx, y - sy) < radius + footprint:
                raise ValueError(
                    f"the start ({sx:g}, {sy:g}) overlaps {kind} {i} at ({x:g}, {y:g})"
                )
        for i, wall in enumerate(arena.walls):
            if _segment_distance(wall.from_m, wall.to_m, sx, sy) < radius + 0.5 * wall.thickness_m:
                raise ValueError(f"the start ({sx:g}, {sy:g}) overlaps interior wall {i}")

    # Building -------------------------------------------------------------------------------

    def _add_walls(self) -> None:
        width, height = self.arena.size_m
        t = WALL_THICKNESS_M
        # Each wall's box, and its inner face as (nx, ny, c): the gap is nx * x + ny * y + c.
        walls = {
            "south": ((-t, -t, width + t, 0.0), (0.0, 1.0, 0.0)),
            "north": ((-t, height, width + t, height + t), (0.0, -1.0, height)),
            "west": ((-t, -t, 0.0, height + t), (1.0, 0.0, 0.0)),
            "east": ((width, -t, width + t, height + t), (-1.0, 0.0, width)),
        }
        static = self.space.static_body
        for name, ((left, bottom, right, top), face) in walls.items():
            shape = pymunk.Poly.create_box_bb(static, pymunk.BB(left, bottom, right, top))
            self._finish_static(shape, self.arena.wall_height_m, COLLISION_WALL)
            self.wall_names[shape] = name
            self.gap_to[shape] = _gap_to_face(*face)
        for i, wall in enumerate(self.arena.walls):
            half = 0.5 * wall.thickness_m
            segment = pymunk.Segment(static, wall.from_m, wall.to_m, half)
            self._finish_static(segment, self._wall_height(wall), COLLISION_WALL)
            self.wall_names[segment] = f"walls.{i}"
            self.gap_to[segment] = _gap_to_segment(wall.from_m, wall.to_m, half)

    def _wall_height(self, wall: Wall) -> float:
        return wall.height_m if wall.height_m is not None else self.arena.wall_height_m

    def _add_circle(
        self, xy: Point, radius_m: float, height_m: float, index: int, collision_type: int
    ) -> pymunk.Shape:
        shape = pymunk.Circle(self.space.static_body, radius_m, xy)
        self._finish_static(shape, height_m, collision_type)
        self.shape_index[shape] = index
        cx, cy = xy
        self.gap_to[shape] = lambda x, y: math.hypot(x - cx, y - cy) - radius_m
        return shape

    def _add_rock(self, rock: Rock, xy: Point, index: int) -> None:
        if rock.size_m is None:
            self._add_circle(xy, rock.radius_m, rock.height_m, index, COLLISION_ROCK)
            return
        length, width = rock.size_m
        transform = pymunk.Transform.translation(*xy).rotated(math.radians(rock.angle_deg))
        half_l, half_w = 0.5 * length, 0.5 * width
        corners = [(-half_l, -half_w), (half_l, -half_w), (half_l, half_w), (-half_l, half_w)]
        shape = pymunk.Poly(self.space.static_body, corners, transform)
        self._finish_static(shape, rock.height_m, COLLISION_ROCK)
        self.shape_index[shape] = index
        self.gap_to[shape] = _gap_to_shape(shape)

    def _finish_static(self, shape: pymunk.Shape, height_m: float, collision_type: int) -> None:
        # Friction multiplies in chipmunk: with 1.0 here the robot's own friction decides.
        shape.friction = 1.0
        shape.elasticity = 0.0
        shape.collision_type = collision_type
        shape.filter = pymunk.ShapeFilter(categories=self._height_bits[height_m])
        self.space.add(shape)

    def _add_robot(self, cfg: BodyConfig, heading: float) -> tuple[pymunk.Body, pymunk.Shape]:
        moment = pymunk.moment_for_circle(cfg.mass_kg, 0.0, cfg.radius_m)
        body = pymunk.Body(cfg.mass_kg, moment)
        body.position = (self.arena.start.x_m, self.arena.start.y_m)
        body.angle = heading
        shape = pymunk.Circle(body, cfg.radius_m)
        shape.friction = cfg.friction
        shape.elasticity = 0.0
        shape.collision_type = COLLISION_ROBOT
        shape.filter = pymunk.ShapeFilter(categories=_ROBOT_CATEGORY)
        self.space.add(body, shape)
        return body, shape
