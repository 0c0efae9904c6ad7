"""The robot's contacts: one event per touch of a wall, rock, lamp base or bucket.

A touch lasts from the moment the robot meets an obstacle until it has been
:data:`CONTACT_RELEASE_M` clear of it: chipmunk ends and begins a contact again when a body
sliding along a curved surface lifts off it for a step, and that is still one touch. Bucket
touches are also counted (the seed's robot must never touch one).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import pymunk

from subsume.backends.sim.arena import (
    COLLISION_BUCKET,
    COLLISION_LAMP,
    COLLISION_ROBOT,
    COLLISION_ROCK,
    COLLISION_WALL,
    ArenaSpace,
)

if TYPE_CHECKING:
    from subsume.backends.sim.world import EventKind

    #: Records one event, ``(kind, data)``, at the world's current time.
    Record = Callable[[EventKind, dict[str, Any]], None]

__all__ = ["CONTACT_RELEASE_M", "Contacts"]

#: How far the robot must get from an obstacle before touching it again counts as a new touch.
CONTACT_RELEASE_M = 0.02


class Contacts:
    """The collision handlers of the robot's shape, and which obstacles it is touching."""

    def __init__(self, built: ArenaSpace, record: Record) -> None:
        self._robot = built.robot
        self._robot_shape = built.robot_shape
        self._shape_index = built.shape_index
        self._wall_names = built.wall_names
        self._gap_to = built.gap_to
        self._clear = built.body_config.radius_m + CONTACT_RELEASE_M
        self._record = record
        #: The obstacles touched and not yet left by ``CONTACT_RELEASE_M``: always this one
        #: set, so that the world can test it for emptiness every step at no cost.
        self.touching: set[pymunk.Shape] = set()
        self.bucket_touches = 0
        space = built.space
        space.on_collision(COLLISION_ROBOT, COLLISION_BUCKET, begin=self._on_bucket)
        space.on_collision(COLLISION_ROBOT, COLLISION_WALL, begin=self._on_wall)
        space.on_collision(COLLISION_ROBOT, COLLISION_ROCK, begin=self._on_rock)
        space.on_collision(COLLISION_ROBOT, COLLISION_LAMP, begin=self._on_lamp)

    def release(self, x: float, y: float) -> None:
        """End the touches of every obstacle the robot, now at ``(x, y)``, has come clear of."""
        clear = self._clear
        gap_to = self._gap_to
        touching = self.touching
        for shape in [s for s in touching if gap_to[s](x, y) > clear]:
            touching.discard(shape)

    def angles(self, heading_rad: float) -> list[float]:
        """Direction of each current contact, radians from ``heading_rad`` (+ = left)."""
        angles: list[float] = []
        robot = self._robot_shape

        def visit(arbiter: pymunk.Arbiter) -> None:
            if not arbiter.contact_point_set.points:
                return
            nx, ny = arbiter.normal
            if arbiter.shapes[0] is not robot:
                nx, ny = -nx, -ny
            angles.append(math.remainder(math.atan2(ny, nx) - heading_rad, math.tau))

        self._robot.each_arbiter(visit)
        return angles

    def _touch(self, arbiter: pymunk.Arbiter) -> pymunk.Shape | None:
        """The obstacle in a beginning contact, or None if it is the same touch as before."""
        a, b = arbiter.shapes
        other = b if a is self._robot_shape else a
        if other in self.touching:
            return None
        self.touching.add(other)
        return other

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
