"""The simulated arena: pymunk physics for a differential-drive robot, lamps and obstacles.

The robot is driven by its two wheels, each a DC motor through a wheel with limited
traction. Every physics step each wheel pushes the body, at the wheel, with its motor's
force: its share of ``max_force_n`` times the commanded power less the wheel's real speed
over ``max_speed_m_s`` (a stalled motor pushes with the power's share of the stall force; a
free one settles at the commanded speed; a moving one with the power off brakes). Its grip
also stops the body sliding sideways, and push and grip together never exceed the wheel's
share of ``max_force_n`` (a friction circle). The robot's velocity is never set directly,
so against a rock the body stalls while the wheels are still commanded, which is the slip
the encoder must see, and it cannot tunnel through walls. The force is recomputed from the
body's real motion every step and is an external force, not a constraint: when the motors
stop, or turn the robot instead, nothing keeps pushing into an obstacle. (A tank-style
drive, a kinematic body pulling through force-limited joints, kept the solver's cached push
against a wedge for ever, motors off or not: a robot wedged between a wall and a rock could
not spin.)

>>> from subsume.config.arena import ArenaConfig, Lamp
>>> from subsume.config.robot import BodyConfig
>>> world = World(ArenaConfig(name="demo", lamps=[Lamp(position_m=(2.5, 2.5))]), BodyConfig(),
...               {}, seed=1)
>>> world.set_wheels(1.0, 1.0)
>>> world.step_until(2.0)
>>> round(world.pose[0], 1)
0.8
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import pymunk

from subsume.backends.sim._chipmunk import BodyAccess, RayCaster, fast_space_step
from subsume.backends.sim.sensors import (
    BULB_SIZE_M2,
    LAMP_GAIN_M2,
    LIGHT_SENSOR_HEIGHT_M,
    BodyState,
    Floor,
    LampGeometry,
    NormalStream,
)
from subsume.config.arena import ArenaConfig, Obstacle, Rock, Wall
from subsume.config.placed import (
    PlacedArena,
    PlacedBucket,
    PlacedLamp,
    PlacedRock,
    PlacedTape,
    PlacedWall,
)
from subsume.config.robot import BodyConfig
from subsume.sensors.base import SensorConfig, SimSensor

EventKind = Literal[
    "bulb_reached", "bucket_contact", "wall_contact", "rock_contact", "lamp_contact"
]
SensorConfigs = Mapping[str, SensorConfig]

#: Walls are boxes this thick outside the arena: far thicker than one step's travel.
WALL_THICKNESS_M = 0.5
#: Overlap chipmunk tolerates between touching shapes; its default (0.1) is meant for pixels.
COLLISION_SLOP_M = 0.0005
#: How far the robot must get from an obstacle before touching it again counts as a new touch.
CONTACT_RELEASE_M = 0.02
#: The robot's own shape category; every other category is one obstacle height.
_ROBOT_CATEGORY = 1
_MAX_HEIGHT_CLASSES = 31

_COLLISION_ROBOT = 1
_COLLISION_BUCKET = 2
_COLLISION_WALL = 3
_COLLISION_ROCK = 4
_COLLISION_LAMP = 5


def _gap_to_face(nx: float, ny: float, c: float) -> Callable[[float, float], float]:
    return lambda x, y: nx * x + ny * y + c


def _gap_to_shape(shape: pymunk.Shape) -> Callable[[float, float], float]:
    return lambda x, y: shape.point_query((x, y)).distance


def _gap_to_segment(
    a: tuple[float, float], b: tuple[float, float], half_thickness: float
) -> Callable[[float, float], float]:
    return lambda x, y: _segment_distance(a, b, x, y) - half_thickness


def _segment_distance(a: tuple[float, float], b: tuple[float, float], x: float, y: float) -> float:
    """Distance from ``(x, y)`` to the segment from ``a`` to ``b``."""
    ax, ay = a
    dx, dy = b[0] - ax, b[1] - ay
    length2 = dx * dx + dy * dy
    t = 0.0 if length2 == 0.0 else max(0.0, min(1.0, ((x - ax) * dx + (y - ay) * dy) / length2))
    return math.hypot(x - (ax + t * dx), y - (ay + t * dy))


@dataclass(frozen=True, slots=True)
class WorldEvent:
    """Something that happened in the arena, at simulated time ``time_s``."""

    time_s: float
    kind: EventKind
    data: dict[str, Any] = field(default_factory=dict)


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


def derive_rng(seed: int, name: str) -> np.random.Generator:
    """An independent generator for ``name``: the same seed and name give the same stream."""
    return np.random.default_rng([seed & 0xFFFF_FFFF_FFFF_FFFF, zlib.crc32(name.encode())])


class LampSchedule:
    """Which lamp lights after the lit one is reached.

    ``sequential`` takes the next index; ``random`` any other lamp; ``nearest`` and
    ``farthest`` measure from the lamp just reached and choose among the lamps not yet lit in
    this round, so that every lamp gets its turn before one repeats. The lamp just reached is
    never chosen again unless it is the only one.
    """

    def __init__(
        self,
        policy: Literal["sequential", "random", "nearest", "farthest"],
        positions_m: Sequence[tuple[float, float]],
        first: int,
        rng: np.random.Generator,
    ) -> None:
        self._policy = policy
        self._positions = list(positions_m)
        self._rng = rng
        self._lit_this_round = {first}

    def after(self, current: int) -> int:
        count = len(self._positions)
        if count == 1:
            return current
        if self._policy == "sequential":
            return (current + 1) % count
        others = [i for i in range(count) if i != current]
        if self._policy == "random":
            return others[int(self._rng.integers(len(others)))]
        fresh = [i for i in others if i not in self._lit_this_round]
        if not fresh:
            self._lit_this_round = {current}
            fresh = others
        cx, cy = self._positions[current]

        def distance(i: int) -> float:
            x, y = self._positions[i]
            return math.hypot(x - cx, y - cy)

        pick = min if self._policy == "nearest" else max
        chosen = pick(fresh, key=distance)
        self._lit_this_round.add(chosen)
        return chosen


class World:
    """The arena, the robot's body and its sensors, stepped one physics step at a time."""

    def __init__(
        self,
        arena: ArenaConfig,
        body: BodyConfig,
        sensors: SensorConfigs,
        seed: int,
        physics_dt_s: float = 0.01,
    ) -> None:
        if not physics_dt_s > 0:
            raise ValueError(f"physics_dt_s must be positive, not {physics_dt_s}")
        self.arena = arena
        self.body_config = body
        self._dt = physics_dt_s
        self._steps = 0
        #: The events not yet drained, oldest first: always this one list, so that a reader
        #: can hold it and test it for emptiness at no cost (read it; never modify it).
        self.pending: list[WorldEvent] = []
        #: Lit lamps reached and bucket touches so far (what a mission scores them as is
        #: the mission's business: see subsume.missions).
        self.lamps_reached = 0
        self.bucket_touches = 0

        start_heading = math.radians(arena.start.heading_deg)
        self._lamp_xy, self._bucket_xy, self._rock_xy, start_heading = self._place(
            derive_rng(seed, "arena"), start_heading
        )
        self._check_start_is_clear()

        self._space = space = pymunk.Space()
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
        self._shape_index: dict[pymunk.Shape, int] = {}
        # Distance from a point to each obstacle's surface; pymunk's point_query builds a
        # result object and costs ten times as much as these for circles and walls.
        self._gap_to: dict[pymunk.Shape, Callable[[float, float], float]] = {}
        self._wall_names: dict[pymunk.Shape, str] = {}
        self._add_walls()
        self._lamp_bases = [
            self._add_circle(xy, lamp.base_radius_m, lamp.base_height_m, i, _COLLISION_LAMP)
            for i, (lamp, xy) in enumerate(zip(arena.lamps, self._lamp_xy, strict=True))
        ]
        for i, (bucket, xy) in enumerate(zip(arena.buckets, self._bucket_xy, strict=True)):
            self._add_circle(xy, bucket.radius_m, bucket.height_m, i, _COLLISION_BUCKET)
        for i, (rock, xy) in enumerate(zip(arena.rocks, self._rock_xy, strict=True)):
            self._add_rock(rock, xy, i)

        self._body = self._add_robot(body, start_heading)
        self._bind_body_accessors()
        self._space_step: Callable[[float], None] = self._first_space_step
        self._touching: set[pymunk.Shape] = set()
        self._add_contact_handlers()

        self._state = BodyState(arena.start.x_m, arena.start.y_m, start_heading)
        self._state.lit_lamp = arena.first_lamp
        self._reach2 = arena.reach_radius_m**2
        # A lamp counts only when the robot enters its radius, not while it stays inside.
        self._armed = not self._inside(arena.first_lamp)
        self._schedule = LampSchedule(
            arena.next_lamp, self._lamp_xy, arena.first_lamp, derive_rng(seed, "world")
        )

        self._floor = Floor(
            arena.floor_reflectance,
            [(list(t.points_m), t.width_m, t.reflectance) for t in arena.tape],
        )
        # Commanded powers, and the constants of the wheel forces.
        self._left = 0.0
        self._right = 0.0
        self._left_m_s = 0.0
        self._right_m_s = 0.0
        self._max_speed = body.max_speed_m_s
        self._inv_max_speed = 1.0 / body.max_speed_m_s
        self._half_base = 0.5 * body.wheel_base_m
        self._wheel_force = 0.5 * body.max_force_n
        traction = body.max_force_n if body.traction_n is None else body.traction_n
        self._wheel_grip = 0.5 * traction
        self._half_mass_per_dt = 0.5 * body.mass_kg / physics_dt_s
        # Each wheel's own surface speed in the latest step: what wheel encoders count.
        self._left_wheel_m_s = 0.0
        self._right_wheel_m_s = 0.0
        self._readers = self._build_sensors(sensors, seed)

    # Time and control -----------------------------------------------------------------------

    @property
    def physics_dt_s(self) -> float:
        return self._dt

    @property
    def time_s(self) -> float:
        """Simulated time: steps times the step, so it never drifts by summing."""
        return self._steps * self._dt

    def set_wheels(self, left: float, right: float) -> None:
        """Command the motor powers, each clamped to [-1, 1]; NaN means 0."""
        # clamp_power written out (``x != x``: NaN): two calls of it cost about 0.4 us, as
        # much as the rest of a control iteration's motor path; tests/backends/sim checks both
        # give the same for every kind of value.
        self._left = 0.0 if left != left else 1.0 if left >= 1.0 else -1.0 if left <= -1.0 else left
        self._right = (
            0.0 if right != right else 1.0 if right >= 1.0 else -1.0 if right <= -1.0 else right
        )

    @property
    def wheels(self) -> tuple[float, float]:
        """The commanded ``(left, right)`` powers, as clamped."""
        return (self._left, self._right)

    def step(self) -> None:
        """Advance one physics step, then record bulbs reached; contacts record themselves.

        A contact is one event (and, for a bucket, one count) per touch: from the moment the
        robot meets an obstacle until it has been ``CONTACT_RELEASE_M`` clear of it.
        """
        s = self._state
        self._drive(s.cos_h, s.sin_h)
        self._steps += 1
        self._space_step(self._dt)
        s.left_wheel_m += self._left_wheel_m_s * self._dt
        s.right_wheel_m += self._right_wheel_m_s * self._dt

        position = self._get_position(self._body_handle)
        x = position.x
        y = position.y
        heading = self._get_angle(self._body_handle)
        ch = math.cos(heading)
        sh = math.sin(heading)
        # The passive wheel rolls along the heading halfway through the step: the bisector of
        # the old and new heading vectors points there.
        mx = s.cos_h + ch
        my = s.sin_h + sh
        norm = math.sqrt(mx * mx + my * my)
        if norm > 1e-9:
            s.travel_m += ((x - s.x_m) * mx + (y - s.y_m) * my) / norm
        s.x_m = x
        s.y_m = y
        s.heading_rad = heading
        s.cos_h = ch
        s.sin_h = sh
        if self._touching:
            self._release_touches(x, y)

        lit = s.lit_lamp
        if lit is not None:
            lx, ly = self._lamp_xy[lit]
            dx = lx - x
            dy = ly - y
            if dx * dx + dy * dy <= self._reach2:
                if self._armed:
                    self._reach(lit)
            elif not self._armed:
                self._armed = True

    def _drive(self, c: float, sn: float) -> None:
        """Set this step's wheel forces from the body's real motion (heading ``(c, sn)``).

        Chipmunk clears a body's force after every step, so nothing is left over.
        """
        handle = self._body_handle
        vel = self._get_velocity(handle)
        vx = vel.x
        vy = vel.y
        forward = vx * c + vy * sn
        rim = self._get_angular_velocity(handle) * self._half_base
        stall = self._wheel_force
        grip = self._wheel_grip
        scale = self._inv_max_speed
        left = stall * (self._left - (forward - rim) * scale)
        right = stall * (self._right - (forward + rim) * scale)
        # Each wheel's grip stops its half of the sideways slide within the step...
        side = self._half_mass_per_dt * (vx * sn - vy * c)
        # ... and shares the wheel's traction with the push.
        left_side = right_side = side
        n = math.sqrt(left * left + side * side)
        if n > grip:
            left *= grip / n
            left_side = side * grip / n
        n = math.sqrt(right * right + side * side)
        if n > grip:
            right *= grip / n
            right_side = side * grip / n
        # The motor's force at its wheel's speed is what reaches the ground: gripping, the wheel
        # turns with the ground under it; slipping (the traction clipped the force), it spins
        # up until its motor's force falls to what the ground takes.
        self._left_wheel_m_s = (self._left - left / stall) / scale
        self._right_wheel_m_s = (self._right - right / stall) / scale
        along = left + right
        across = left_side + right_side
        self._set_force(handle, (along * c - across * sn, along * sn + across * c))
        self._set_torque(handle, (right - left) * self._half_base)

    def step_until(self, t_s: float) -> None:
        """Step while a whole step still fits before ``t_s`` (to half a step)."""
        half = 0.5 * self._dt
        step = self.step
        while self._steps * self._dt + half <= t_s:
            step()

    # Observations ---------------------------------------------------------------------------

    def read_raw(self, sensor_name: str) -> tuple[int, ...]:
        """The raw readings the hardware would send: ADC counts, ``(tick_count,)``, or
        ``(left, right)`` switch states (0 or 1) for a bumper."""
        try:
            reader = self._readers[sensor_name]
        except KeyError:
            return self.reader(sensor_name)()  # raises the KeyError that names the sensors
        return reader()

    def reader(self, sensor_name: str) -> Callable[[], tuple[int, ...]]:
        """The function behind :meth:`read_raw` for one sensor, for a caller that reads it
        often (the sim backend binds each sensor's once per run)."""
        try:
            return self._readers[sensor_name]
        except KeyError:
            known = ", ".join(sorted(self._readers)) or "none"
            raise KeyError(f"no sensor named '{sensor_name}' (sensors: {known})") from None

    def sensor_model(self, sensor_name: str) -> SimSensor:
        """The model behind a sensor, for its noise-free values (``intensities``, ``distances``)."""
        return self._models[sensor_name]

    @property
    def pose(self) -> tuple[float, float, float]:
        """``(x_m, y_m, heading_rad)``, the heading in [-pi, pi]."""
        s = self._state
        return (s.x_m, s.y_m, math.remainder(s.heading_rad, math.tau))

    @property
    def velocity(self) -> tuple[float, float]:
        """The body's actual ``(forward_m_s, angular_rad_s)``."""
        vx, vy = self._body.velocity
        s = self._state
        return (vx * s.cos_h + vy * s.sin_h, self._body.angular_velocity)

    @property
    def travel_m(self) -> float:
        """Signed distance the body has really moved along its heading."""
        return self._state.travel_m

    @property
    def lit_lamp(self) -> int | None:
        return self._state.lit_lamp

    @property
    def done(self) -> bool:
        """Whether the arena's ``end_after_bulbs`` has been met."""
        goal = self.arena.end_after_bulbs
        return goal is not None and self.lamps_reached >= goal

    @property
    def has_events(self) -> bool:
        """Whether anything happened since the previous drain (cheap to ask every iteration)."""
        return bool(self.pending)

    def drain_events(self) -> list[WorldEvent]:
        """The events since the previous drain, oldest first (a new list; ``pending`` empties)."""
        events = self.pending[:]
        self.pending.clear()
        return events

    def snapshot(self) -> dict[str, Any]:
        """The arena as placed for this seed, in plain JSON-ready types, for plots and traces."""
        return self.placed().to_json()

    def placed(self) -> PlacedArena:
        """The arena as placed for this seed (see :mod:`subsume.config.placed`)."""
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
                for lamp, xy in zip(arena.lamps, self._lamp_xy, strict=True)
            ),
            buckets=tuple(
                PlacedBucket(xy, b.radius_m, b.height_m)
                for b, xy in zip(arena.buckets, self._bucket_xy, strict=True)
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
                for rock, xy in zip(arena.rocks, self._rock_xy, strict=True)
            ),
            tape=tuple(PlacedTape(tuple(t.points_m), t.width_m) for t in arena.tape),
            start=(arena.start.x_m, arena.start.y_m, self._start_heading),
            lit_lamp=self._state.lit_lamp,
        )

    # Building -------------------------------------------------------------------------------

    def _place(
        self, rng: np.random.Generator, heading: float
    ) -> tuple[
        list[tuple[float, float]], list[tuple[float, float]], list[tuple[float, float]], float
    ]:
        arena = self.arena
        jitter = arena.randomise.positions_m
        width, height = arena.size_m
        sx, sy = arena.start.x_m, arena.start.y_m
        clearance = self.body_config.radius_m + 0.02

        def place(x: float, y: float, footprint: float) -> tuple[float, float]:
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
        self._start_heading = heading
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
        solid: list[tuple[str, int, tuple[float, float], Obstacle | None, float]] = [
            *(
                ("lamp", i, xy, None, lamp.base_radius_m)
                for i, (lamp, xy) in enumerate(zip(arena.lamps, self._lamp_xy, strict=True))
            ),
            *(
                ("bucket", i, xy, b, b.footprint_radius_m())
                for i, (b, xy) in enumerate(zip(arena.buckets, self._bucket_xy, strict=True))
            ),
            *(
                ("rock", i, xy, r, r.footprint_radius_m())
                for i, (r, xy) in enumerate(zip(arena.rocks, self._rock_xy, strict=True))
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

    def _obstacle_filter(self, height_m: float) -> pymunk.ShapeFilter:
        return pymunk.ShapeFilter(categories=self._height_bits[height_m])

    def _tall_filter(self, min_height_m: float) -> pymunk.ShapeFilter | None:
        """A query filter that hits only obstacles at least ``min_height_m`` tall."""
        mask = 0
        for h, bit in self._height_bits.items():
            if h >= min_height_m:
                mask |= bit
        return pymunk.ShapeFilter(mask=mask) if mask else None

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
        static = self._space.static_body
        for name, ((left, bottom, right, top), face) in walls.items():
            shape = pymunk.Poly.create_box_bb(static, pymunk.BB(left, bottom, right, top))
            self._finish_static(shape, self.arena.wall_height_m, _COLLISION_WALL)
            self._wall_names[shape] = name
            self._gap_to[shape] = _gap_to_face(*face)
        for i, wall in enumerate(self.arena.walls):
            half = 0.5 * wall.thickness_m
            segment = pymunk.Segment(static, wall.from_m, wall.to_m, half)
            self._finish_static(segment, self._wall_height(wall), _COLLISION_WALL)
            self._wall_names[segment] = f"walls.{i}"
            self._gap_to[segment] = _gap_to_segment(wall.from_m, wall.to_m, half)

    def _wall_height(self, wall: Wall) -> float:
        return wall.height_m if wall.height_m is not None else self.arena.wall_height_m

    def _add_circle(
        self,
        xy: tuple[float, float],
        radius_m: float,
        height_m: float,
        index: int,
        collision_type: int,
    ) -> pymunk.Shape:
        shape = pymunk.Circle(self._space.static_body, radius_m, xy)
        self._finish_static(shape, height_m, collision_type)
        self._shape_index[shape] = index
        cx, cy = xy
        self._gap_to[shape] = lambda x, y: math.hypot(x - cx, y - cy) - radius_m
        return shape

    def _add_rock(self, rock: Rock, xy: tuple[float, float], index: int) -> None:
        if rock.size_m is None:
            self._add_circle(xy, rock.radius_m, rock.height_m, index, _COLLISION_ROCK)
            return
        length, width = rock.size_m
        transform = pymunk.Transform.translation(*xy).rotated(math.radians(rock.angle_deg))
        half_l, half_w = 0.5 * length, 0.5 * width
        corners = [(-half_l, -half_w), (half_l, -half_w), (half_l, half_w), (-half_l, half_w)]
        shape = pymunk.Poly(self._space.static_body, corners, transform)
        self._finish_static(shape, rock.height_m, _COLLISION_ROCK)
        self._shape_index[shape] = index
        self._gap_to[shape] = _gap_to_shape(shape)

    def _finish_static(self, shape: pymunk.Shape, height_m: float, collision_type: int) -> None:
        # Friction multiplies in chipmunk: with 1.0 here the robot's own friction decides.
        shape.friction = 1.0
        shape.elasticity = 0.0
        shape.collision_type = collision_type
        shape.filter = self._obstacle_filter(height_m)
        self._space.add(shape)

    def _add_robot(self, cfg: BodyConfig, heading: float) -> pymunk.Body:
        space = self._space
        moment = pymunk.moment_for_circle(cfg.mass_kg, 0.0, cfg.radius_m)
        body = pymunk.Body(cfg.mass_kg, moment)
        body.position = (self.arena.start.x_m, self.arena.start.y_m)
        body.angle = heading
        shape = pymunk.Circle(body, cfg.radius_m)
        shape.friction = cfg.friction
        shape.elasticity = 0.0
        shape.collision_type = _COLLISION_ROBOT
        shape.filter = pymunk.ShapeFilter(categories=_ROBOT_CATEGORY)
        self._robot_shape = shape
        space.add(body, shape)
        return body

    def _first_space_step(self, dt: float) -> None:
        # The first step goes through pymunk (it checks every body's mass once); later steps
        # call chipmunk directly (see _chipmunk). About 12% of a run.
        self._space.step(dt)
        self._space_step = fast_space_step(self._space)

    def _bind_body_accessors(self) -> None:
        body = BodyAccess(self._body)
        self._body_handle: Any = body.handle
        self._get_position: Callable[[Any], Any] = body.get_position
        self._get_angle: Callable[[Any], float] = body.get_angle
        self._get_velocity: Callable[[Any], Any] = body.get_velocity
        self._get_angular_velocity: Callable[[Any], float] = body.get_angular_velocity
        self._set_force: Callable[[Any, tuple[float, float]], None] = body.set_force
        self._set_torque: Callable[[Any, float], None] = body.set_torque

    def _add_contact_handlers(self) -> None:
        space = self._space
        space.on_collision(_COLLISION_ROBOT, _COLLISION_BUCKET, begin=self._on_bucket)
        space.on_collision(_COLLISION_ROBOT, _COLLISION_WALL, begin=self._on_wall)
        space.on_collision(_COLLISION_ROBOT, _COLLISION_ROCK, begin=self._on_rock)
        space.on_collision(_COLLISION_ROBOT, _COLLISION_LAMP, begin=self._on_lamp)

    def _touch(self, arbiter: pymunk.Arbiter) -> pymunk.Shape | None:
        """The obstacle in a beginning contact, or None if it is the same touch as before.

        Chipmunk ends and begins a contact again when a body sliding along a curved surface
        lifts off it for a step. A touch is new only once the robot has been at least
        ``CONTACT_RELEASE_M`` clear of that obstacle since the previous one.
        """
        a, b = arbiter.shapes
        other = b if a is self._robot_shape else a
        if other in self._touching:
            return None
        self._touching.add(other)
        return other

    def _release_touches(self, x: float, y: float) -> None:
        clear = self.body_config.radius_m + CONTACT_RELEASE_M
        gap_to = self._gap_to
        for shape in [s for s in self._touching if gap_to[s](x, y) > clear]:
            self._touching.discard(shape)

    def _on_bucket(self, arbiter: pymunk.Arbiter, _space: pymunk.Space, _data: Any) -> None:
        other = self._touch(arbiter)
        if other is not None:
            self.bucket_touches += 1
            index = self._shape_index[other]
            self._record("bucket_contact", {"bucket": index, "count": self.bucket_touches})

    def _on_wall(self, arbiter: pymunk.Arbiter, _space: pymunk.Space, _data: Any) -> None:
        other = self._touch(arbiter)
        if other is not None:
            self._record("wall_contact", {"wall": self._wall_names[other]})

    def _on_rock(self, arbiter: pymunk.Arbiter, _space: pymunk.Space, _data: Any) -> None:
        other = self._touch(arbiter)
        if other is not None:
            self._record("rock_contact", {"rock": self._shape_index[other]})

    def _on_lamp(self, arbiter: pymunk.Arbiter, _space: pymunk.Space, _data: Any) -> None:
        other = self._touch(arbiter)
        if other is not None:
            self._record("lamp_contact", {"lamp": self._shape_index[other]})

    def _record(self, kind: EventKind, data: dict[str, Any]) -> None:
        self.pending.append(WorldEvent(self.time_s, kind, data))

    def _build_sensors(
        self, sensors: SensorConfigs, seed: int
    ) -> dict[str, Callable[[], tuple[int, ...]]]:
        arena = self.arena
        self._seed = seed
        self._rays = rays = RayCaster(self._space)
        self._casters: dict[float, Callable[[float, float, float, float], float]] = {}
        lamps = []
        for i, (lamp, (x, y)) in enumerate(zip(arena.lamps, self._lamp_xy, strict=True)):
            rise = lamp.height_m - LIGHT_SENSOR_HEIGHT_M
            # Only buckets and other shapes taller than the bulb cast a shadow.
            shadow_filter = self._tall_filter(lamp.height_m) if arena.shadows else None
            lamps.append(
                LampGeometry(
                    x_m=x,
                    y_m=y,
                    gain_m2=lamp.power * LAMP_GAIN_M2,
                    d0_m2=rise * rise + BULB_SIZE_M2,
                    shadowed=None
                    if shadow_filter is None
                    else _shadow_test(rays, (x, y), shadow_filter, self._lamp_bases[i]),
                )
            )
        self._lamp_geometry = tuple(lamps)
        self._models: dict[str, SimSensor] = {
            name: cfg.sim_model(name, self) for name, cfg in sensors.items()
        }
        return {name: model.read for name, model in self._models.items()}

    # What sensor models read (the SimWorld protocol of subsume.sensors.base) ----------------

    @property
    def state(self) -> BodyState:
        return self._state

    @property
    def body_radius_m(self) -> float:
        return self.body_config.radius_m

    @property
    def ambient(self) -> float:
        return self.arena.ambient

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
        angles: list[float] = []
        heading = self._state.heading_rad
        robot = self._robot_shape

        def visit(arbiter: pymunk.Arbiter) -> None:
            if not arbiter.contact_point_set.points:
                return
            nx, ny = arbiter.normal
            if arbiter.shapes[0] is not robot:
                nx, ny = -nx, -ny
            angles.append(math.remainder(math.atan2(ny, nx) - heading, math.tau))

        self._body.each_arbiter(visit)
        return angles

    def floor_reflectance(self, x_m: float, y_m: float) -> float:
        return self._floor.reflectance(x_m, y_m)

    # Lamps ----------------------------------------------------------------------------------

    def _inside(self, lamp: int) -> bool:
        lx, ly = self._lamp_xy[lamp]
        s = self._state
        return (lx - s.x_m) ** 2 + (ly - s.y_m) ** 2 <= self._reach2

    def _reach(self, lamp: int) -> None:
        self.lamps_reached += 1
        nxt = self._schedule.after(lamp)
        self._state.lit_lamp = nxt
        self._armed = not self._inside(nxt)
        self._record("bulb_reached", {"lamp": lamp, "next": nxt, "count": self.lamps_reached})
