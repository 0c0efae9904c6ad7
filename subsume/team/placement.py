"""Where a team's robots start: given poses first, then seeded random places with room.

Every robot is a disc; the arena's lamp bases, buckets and rocks (as placed for the seed),
its interior walls and its outer walls are kept ``clearance_m`` clear of it, and so is every
robot placed before it. A robot without a pose takes the first of ``attempts`` uniform draws
that fits; when none does, the placement stops with one sentence saying how many fitted.

>>> import numpy as np
>>> spots = place_discs((2.0, 2.0), [], [], [None, None], [0.1, 0.1], 0.05, 50,
...                     np.random.default_rng(1), ["a", "b"])
>>> len(spots), math.dist(spots[0][:2], spots[1][:2]) >= 0.25
(2, True)
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = ["PlacementError", "place_discs"]

Circle = tuple[float, float, float]
Segment = tuple[tuple[float, float], tuple[float, float], float]
Pose = tuple[float, float, float]


class PlacementError(ValueError):
    """The robots do not fit: the message says which one, and what to change."""


def _segment_gap(seg: Segment, x: float, y: float) -> float:
    (ax, ay), (bx, by), half = seg
    dx, dy = bx - ax, by - ay
    length2 = dx * dx + dy * dy
    t = 0.0 if length2 == 0.0 else max(0.0, min(1.0, ((x - ax) * dx + (y - ay) * dy) / length2))
    return math.hypot(x - (ax + t * dx), y - (ay + t * dy)) - half


def place_discs(
    size_m: tuple[float, float],
    obstacles: Sequence[Circle],
    walls: Sequence[Segment],
    poses: Sequence[Pose | None],
    radii: Sequence[float],
    clearance_m: float,
    attempts: int,
    rng: np.random.Generator,
    names: Sequence[str],
) -> list[Pose]:
    """One pose per robot (``poses[i]`` where given), none overlapping anything."""
    width, height = size_m
    placed: list[Circle] = []
    out: list[Pose | None] = [None] * len(poses)

    def clash(x: float, y: float, r: float) -> str | None:
        if not (r <= x <= width - r and r <= y <= height - r):
            return "an outer wall"
        for i, (ox, oy, orad) in enumerate(obstacles):
            if math.hypot(x - ox, y - oy) < r + orad + clearance_m:
                return f"obstacle {i} at ({ox:g}, {oy:g})"
        for i, wall in enumerate(walls):
            if _segment_gap(wall, x, y) < r + clearance_m:
                return f"interior wall {i}"
        for j, (px, py, pr) in enumerate(placed):
            if math.hypot(x - px, y - py) < r + pr + clearance_m:
                return f"robot {placed_names[j]}"
        return None

    placed_names: list[str] = []
    order = [i for i, p in enumerate(poses) if p is not None]
    order += [i for i, p in enumerate(poses) if p is None]
    for i in order:
        r = radii[i]
        given = poses[i]
        if given is not None:
            x, y, _ = given
            what = clash(x, y, r)
            if what is not None:
                raise PlacementError(
                    f"robot {names[i]} at ({x:g}, {y:g}) overlaps {what}: move its pose"
                )
            pose: Pose = given
        else:
            found: Pose | None = None
            for _ in range(attempts):
                # Always three draws per try, so one robot's luck never shifts the next's.
                ux, uy, uh = rng.random(3).tolist()
                x = r + ux * (width - 2 * r)
                y = r + uy * (height - 2 * r)
                if clash(x, y, r) is None:
                    found = (x, y, math.remainder(uh * math.tau, math.tau))
                    break
            if found is None:
                done = len(placed)
                raise PlacementError(
                    f"the robots do not fit: {done} of {len(poses)} placed, no room for"
                    f" {names[i]} after {attempts} tries in the {width:g} m x {height:g} m"
                    " arena; place fewer robots, use a bigger arena or a smaller"
                    " placement.clearance_m"
                )
            pose = found
        placed.append((pose[0], pose[1], r))
        placed_names.append(names[i])
        out[i] = pose
    return [p for p in out if p is not None]
