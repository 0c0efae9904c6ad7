"""Generated arenas: a seeded family of rooms that are valid and solvable by construction.

One seed gives one arena, the same on every machine. Every arena obeys three rules, checked
by :func:`arena_problems` before it is returned:

* every gap between two obstacles (outer walls, interior walls, lamp bases, buckets, rocks)
  is either **passable** (at least ``2 r + 0.16`` m for a robot of radius ``r``) or
  **closed** (at most ``2 r - 0.04`` m: too narrow to enter, a pocket at most);
* every lamp is **reachable**: a robot-sized disc can roll from the start to within the
  reach radius of it;
* no lamp is **enclosed by buckets**: that path exists keeping ``BUCKET_MARGIN_M`` further
  from every bucket, and no bucket's edge is within 0.5 m of a lamp.

Seeds 0 to 9999 are the tuning family; seeds from :data:`HOLDOUT_FIRST_SEED` on are the
holdout family, which robot files are never tuned on (``docs/robot4.md``).

>>> arena = generate_arena(7)
>>> 3.0 <= arena.size_m[0] <= 5.0 and 3 <= len(arena.lamps) <= 5
True
>>> arena_problems(arena)
[]
>>> generate_arena(7) == arena
True
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from subsume.errors import UsageError
from subsume.schema.arena import ArenaConfig, Bucket, Lamp, Pose, Rock, Wall
from subsume.text import plural

__all__ = [
    "HOLDOUT_FIRST_SEED",
    "Ranges",
    "arena_problems",
    "arena_yaml",
    "family_seeds",
    "generate_arena",
]

#: First seed of the holdout family: robot files are tuned on seeds below it only.
HOLDOUT_FIRST_SEED = 10_000
#: The robot radius the rules are checked for unless told otherwise (robot4's).
ROBOT_RADIUS_M = 0.12
#: A passable gap is this much wider than the robot; a closed one this much narrower.
PASS_MARGIN_M = 0.16
CLOSED_MARGIN_M = 0.04
#: The clearance from buckets a path to a lamp must keep, besides the robot's radius.
BUCKET_MARGIN_M = 0.10
#: No bucket's edge is nearer a lamp's centre than this.
LAMP_BUCKET_CLEARANCE_M = 0.5
#: Lamps stand at least this far from the outer walls and from each other.
LAMP_WALL_CLEARANCE_M = 0.45
LAMP_SPACING_M = 1.0
#: Other obstacles keep this far from a lamp's centre, so its reach disc stays open.
LAMP_OBSTACLE_CLEARANCE_M = 0.45
#: Resolution of the reachability check.
GRID_M = 0.02
_ATTEMPTS = 400


@dataclass(frozen=True)
class Ranges:
    """The ranges a family draws from (the issue's: 3-5 m sides, 3-5 lamps, ...)."""

    side_m: tuple[float, float] = (3.0, 5.0)
    lamps: tuple[int, int] = (3, 5)
    buckets: tuple[int, int] = (4, 7)
    rocks: tuple[int, int] = (3, 6)
    walls: tuple[int, int] = (0, 2)
    ambient: tuple[float, float] = (0.08, 0.26)


# Obstacles for the gap rules: ("circle", x, y, r), ("capsule", ax, ay, bx, by, half),
# ("plane", nx, ny, c) for an outer wall whose free side is nx * x + ny * y + c > 0.
_Shape = tuple[Any, ...]


def _segment_distance(ax: float, ay: float, bx: float, by: float, x: float, y: float) -> float:
    dx, dy = bx - ax, by - ay
    length2 = dx * dx + dy * dy
    t = 0.0 if length2 == 0.0 else max(0.0, min(1.0, ((x - ax) * dx + (y - ay) * dy) / length2))
    return math.hypot(x - (ax + t * dx), y - (ay + t * dy))


def _segments_cross(a: _Shape, b: _Shape) -> bool:
    def orient(px: float, py: float, qx: float, qy: float, rx: float, ry: float) -> float:
        return (qx - px) * (ry - py) - (qy - py) * (rx - px)

    _, ax, ay, bx, by, _ = a
    _, cx, cy, dx, dy, _ = b
    d1 = orient(cx, cy, dx, dy, ax, ay)
    d2 = orient(cx, cy, dx, dy, bx, by)
    d3 = orient(ax, ay, bx, by, cx, cy)
    d4 = orient(ax, ay, bx, by, dx, dy)
    return d1 * d2 < 0 and d3 * d4 < 0


def _gap(a: _Shape, b: _Shape) -> float:
    """The free distance between two obstacles' surfaces (negative where they overlap)."""
    return float(_surface_gap(a, b))


def _surface_gap(a: _Shape, b: _Shape) -> Any:
    if a[0] == "plane":
        a, b = b, a
    if b[0] == "plane":
        _, nx, ny, c = b
        if a[0] == "circle":
            _, x, y, r = a
            return nx * x + ny * y + c - r
        if a[0] == "plane":
            return math.inf  # outer walls meet at corners only
        _, ax, ay, bx, by, half = a
        return min(nx * ax + ny * ay + c, nx * bx + ny * by + c) - half
    if a[0] == "capsule":
        a, b = b, a
    if a[0] == "circle":
        _, x, y, r = a
        if b[0] == "circle":
            return math.hypot(x - b[1], y - b[2]) - r - b[3]
        _, ax, ay, bx, by, half = b
        return _segment_distance(ax, ay, bx, by, x, y) - r - half
    if _segments_cross(a, b):
        return -1.0
    _, ax, ay, bx, by, ha = a
    _, cx, cy, dx, dy, hb = b
    d = min(
        _segment_distance(cx, cy, dx, dy, ax, ay),
        _segment_distance(cx, cy, dx, dy, bx, by),
        _segment_distance(ax, ay, bx, by, cx, cy),
        _segment_distance(ax, ay, bx, by, dx, dy),
    )
    return d - ha - hb


def _shapes(arena: ArenaConfig) -> list[tuple[str, _Shape]]:
    width, height = arena.size_m
    out: list[tuple[str, _Shape]] = [
        ("the south wall", ("plane", 0.0, 1.0, 0.0)),
        ("the north wall", ("plane", 0.0, -1.0, height)),
        ("the west wall", ("plane", 1.0, 0.0, 0.0)),
        ("the east wall", ("plane", -1.0, 0.0, width)),
    ]
    for i, w in enumerate(arena.walls):
        out.append((f"walls.{i}", ("capsule", *w.from_m, *w.to_m, 0.5 * w.thickness_m)))
    for i, lamp in enumerate(arena.lamps):
        out.append((f"lamps.{i}", ("circle", *lamp.position_m, lamp.base_radius_m)))
    for i, b in enumerate(arena.buckets):
        out.append((f"buckets.{i}", ("circle", *b.position_m, b.radius_m)))
    for i, r in enumerate(arena.rocks):
        out.append((f"rocks.{i}", ("circle", *r.position_m, r.footprint_radius_m())))
    return out


def _gap_ok(gap: float, radius_m: float) -> bool:
    return gap >= 2 * radius_m + PASS_MARGIN_M or gap <= 2 * radius_m - CLOSED_MARGIN_M


def _free_grid(arena: ArenaConfig, radius_m: float, bucket_margin_m: float) -> np.ndarray:
    """Cells where the robot's centre can be, on a ``GRID_M`` grid (``[ix, iy]``)."""
    width, height = arena.size_m
    xs = (np.arange(int(width / GRID_M)) + 0.5) * GRID_M
    ys = (np.arange(int(height / GRID_M)) + 0.5) * GRID_M
    x, y = np.meshgrid(xs, ys, indexing="ij")
    free: np.ndarray = (
        (x >= radius_m) & (x <= width - radius_m) & (y >= radius_m) & (y <= height - radius_m)
    )
    inflate = radius_m + 0.5 * GRID_M
    for w in arena.walls:
        (ax, ay), (bx, by) = w.from_m, w.to_m
        dx, dy = bx - ax, by - ay
        t = np.clip(((x - ax) * dx + (y - ay) * dy) / (dx * dx + dy * dy), 0.0, 1.0)
        d = np.hypot(x - (ax + t * dx), y - (ay + t * dy))
        free &= d > 0.5 * w.thickness_m + inflate
    circles = [(*lamp.position_m, lamp.base_radius_m) for lamp in arena.lamps]
    circles += [(*b.position_m, b.radius_m + bucket_margin_m) for b in arena.buckets]
    circles += [(*r.position_m, r.footprint_radius_m()) for r in arena.rocks]
    for cx, cy, r in circles:
        free &= np.hypot(x - cx, y - cy) > r + inflate
    return free


def _flood(free: np.ndarray, start: tuple[int, int]) -> np.ndarray:
    """The cells of ``free`` 4-connected to ``start``."""
    seen = np.zeros_like(free)
    if not free[start]:
        return seen
    seen[start] = True
    while True:
        grown = seen.copy()
        grown[1:, :] |= seen[:-1, :]
        grown[:-1, :] |= seen[1:, :]
        grown[:, 1:] |= seen[:, :-1]
        grown[:, :-1] |= seen[:, 1:]
        grown &= free
        if np.array_equal(grown, seen):
            return seen
        # Jump ahead along rows and columns: open floor fills in a few passes, not hundreds.
        seen = _sweep(grown, free)


def _sweep(seen: np.ndarray, free: np.ndarray) -> np.ndarray:
    out = seen.copy()
    for axis in (0, 1):
        for reverse in (False, True):
            a = np.flip(out, axis) if reverse else out
            f = np.flip(free, axis) if reverse else free
            a = np.moveaxis(a, axis, 0).copy()
            f = np.moveaxis(f, axis, 0)
            for i in range(1, a.shape[0]):
                a[i] |= a[i - 1] & f[i]
            a = np.moveaxis(a, 0, axis)
            out = np.flip(a, axis) if reverse else a
    return out


def _unreachable_lamps(arena: ArenaConfig, radius_m: float, bucket_margin_m: float) -> list[int]:
    free = _free_grid(arena, radius_m, bucket_margin_m)
    start = (int(arena.start.x_m / GRID_M), int(arena.start.y_m / GRID_M))
    if not free[start]:
        return list(range(len(arena.lamps)))
    reached = _flood(free, start)
    xs = (np.arange(free.shape[0]) + 0.5) * GRID_M
    ys = (np.arange(free.shape[1]) + 0.5) * GRID_M
    x, y = np.meshgrid(xs, ys, indexing="ij")
    out = []
    for i, lamp in enumerate(arena.lamps):
        lx, ly = lamp.position_m
        near = np.hypot(x - lx, y - ly) <= arena.reach_radius_m - GRID_M
        if not (reached & near).any():
            out.append(i)
    return out


def arena_problems(arena: ArenaConfig, radius_m: float = ROBOT_RADIUS_M) -> list[str]:
    """Every way ``arena`` breaks the generator's rules, as sentences (empty: none)."""
    problems: list[str] = []
    shapes = _shapes(arena)
    for i, (name_a, a) in enumerate(shapes):
        for name_b, b in shapes[i + 1 :]:
            gap = _gap(a, b)
            if not _gap_ok(gap, radius_m):
                problems.append(f"the gap between {name_a} and {name_b} is {gap:.3f} m")
    for i, lamp in enumerate(arena.lamps):
        for j, bucket in enumerate(arena.buckets):
            edge = math.dist(lamp.position_m, bucket.position_m) - bucket.radius_m
            if edge < LAMP_BUCKET_CLEARANCE_M:
                problems.append(f"buckets.{j} is {edge:.3f} m from lamps.{i}")
    for i in _unreachable_lamps(arena, radius_m + 0.01, 0.0):
        problems.append(f"lamps.{i} cannot be reached from the start")
    for i in _unreachable_lamps(arena, radius_m + 0.01, BUCKET_MARGIN_M):
        problems.append(f"lamps.{i} is enclosed by buckets")
    return problems


def _pick(rng: np.random.Generator, given: int | None, span: tuple[int, int]) -> int:
    return given if given is not None else int(rng.integers(span[0], span[1] + 1))


def _r3(v: float) -> float:
    return round(float(v), 3)


class _Builder:
    """Places one arena's items one at a time, each clear of those placed before."""

    def __init__(
        self, rng: np.random.Generator, size_m: tuple[float, float], radius_m: float
    ) -> None:
        self.rng = rng
        self.width, self.height = size_m
        self.radius = radius_m
        base = ArenaConfig(name="x", size_m=size_m, lamps=[Lamp(position_m=(1.0, 1.0))])
        self.shapes: list[_Shape] = [s for _, s in _shapes(base)[:4]]

    def fits(self, shape: _Shape) -> bool:
        # Closed gaps are allowed, overlaps are not (but a partition stands on its wall).
        least = -math.inf if shape[0] == "capsule" else 0.0
        for s in self.shapes:
            gap = _gap(shape, s)
            if gap < least or not _gap_ok(gap, self.radius):
                return False
        return True

    def point(self, margin: float) -> tuple[float, float]:
        x, y = self.rng.uniform((margin, margin), (self.width - margin, self.height - margin))
        return (_r3(x), _r3(y))

    def wall(self) -> Wall | None:
        rng = self.rng
        for _ in range(_ATTEMPTS):
            length = float(rng.uniform(0.8, 1.6))
            vertical = bool(rng.integers(2))
            along = self.height if vertical else self.width
            across = self.width if vertical else self.height
            if length > along - 2 * self.radius - PASS_MARGIN_M - 0.1:
                continue
            c = _r3(rng.uniform(0.8, across - 0.8))
            if rng.integers(2):  # a partition standing out from an outer wall
                s = 0.0 if rng.integers(2) else along
                e = s + length if s == 0.0 else s - length
            else:
                s = float(rng.uniform(0.6, along - 0.6 - length))
                e = s + length
            s, e = _r3(s), _r3(e)
            ends = ((c, s), (c, e)) if vertical else ((s, c), (e, c))
            shape: _Shape = ("capsule", *ends[0], *ends[1], 0.025)
            if self.fits(shape):
                self.shapes.append(shape)
                return Wall(from_m=ends[0], to_m=ends[1])
        return None

    def circle(
        self,
        radius_m: float,
        margin: float,
        keep_from: Sequence[tuple[float, float, float]] = (),
        hug_wall: bool = False,
        clear_m: float | None = None,
    ) -> tuple[float, float] | None:
        """A free place for a circle; with ``clear_m``, that far from everything instead of
        obeying the gap rules (the start)."""
        for _ in range(_ATTEMPTS):
            if hug_wall:
                x, y = self._against_wall(radius_m)
            else:
                x, y = self.point(margin)
            if any(math.hypot(x - kx, y - ky) < d for kx, ky, d in keep_from):
                continue
            shape: _Shape = ("circle", x, y, radius_m)
            if clear_m is not None:
                if all(_gap(shape, s) >= clear_m for s in self.shapes):
                    return (x, y)
            elif self.fits(shape):
                self.shapes.append(shape)
                return (x, y)
        return None

    def _against_wall(self, radius_m: float) -> tuple[float, float]:
        # A rock with a closed gap to a wall: the pocket a robot can drive into.
        rng = self.rng
        gap = float(rng.uniform(0.0, 2 * self.radius - CLOSED_MARGIN_M - 0.01))
        off = radius_m + gap
        side = int(rng.integers(4))
        if side in (0, 1):
            x = float(rng.uniform(0.5, self.width - 0.5))
            y = off if side == 0 else self.height - off
        else:
            y = float(rng.uniform(0.5, self.height - 0.5))
            x = off if side == 2 else self.width - off
        return (_r3(x), _r3(y))


def generate_arena(
    seed: int,
    *,
    size_m: tuple[float, float] | None = None,
    lamps: int | None = None,
    buckets: int | None = None,
    rocks: int | None = None,
    walls: int | None = None,
    ambient: float | None = None,
    ranges: Ranges = Ranges(),
    robot_radius_m: float = ROBOT_RADIUS_M,
) -> ArenaConfig:
    """The arena of ``seed``; what is given is fixed, the rest is drawn from ``ranges``.

    Raises :class:`~subsume.errors.UsageError` when no arena with what was asked fits (too
    many obstacles for the room).
    """
    rng = np.random.default_rng([0x5EED_A7E4A, seed & 0xFFFF_FFFF_FFFF_FFFF])
    asked = size_m, lamps, buckets, rocks, walls, ambient
    for _ in range(50):
        arena = _try(rng, seed, *asked, ranges, robot_radius_m)
        if arena is not None and not arena_problems(arena, robot_radius_m):
            return arena
    raise UsageError(
        f"no arena fits what was asked for seed {seed}: ask for fewer obstacles or a larger room"
    )


def _try(
    rng: np.random.Generator,
    seed: int,
    size_m: tuple[float, float] | None,
    n_lamps: int | None,
    n_buckets: int | None,
    n_rocks: int | None,
    n_walls: int | None,
    ambient: float | None,
    ranges: Ranges,
    radius_m: float,
) -> ArenaConfig | None:
    lo, hi = ranges.side_m
    width, height = (
        size_m
        if size_m is not None
        else (
            round(float(rng.uniform(lo, hi)), 1),
            round(float(rng.uniform(lo, hi)), 1),
        )
    )
    counts = [
        _pick(rng, n, span)
        for n, span in (
            (n_lamps, ranges.lamps),
            (n_buckets, ranges.buckets),
            (n_rocks, ranges.rocks),
            (n_walls, ranges.walls),
        )
    ]
    k_lamps, k_buckets, k_rocks, k_walls = counts
    room_light = ambient if ambient is not None else _r3(rng.uniform(*ranges.ambient))
    b = _Builder(rng, (width, height), radius_m)

    placed_walls = [b.wall() for _ in range(k_walls)]
    lamp_xy: list[tuple[float, float]] = []
    for _ in range(k_lamps):
        keep = [(x, y, LAMP_SPACING_M) for x, y in lamp_xy]
        xy = b.circle(0.05, LAMP_WALL_CLEARANCE_M, keep)
        if xy is None:
            return None
        lamp_xy.append(xy)
    lamp_keep = [(x, y, LAMP_OBSTACLE_CLEARANCE_M) for x, y in lamp_xy]
    bucket_list: list[Bucket] = []
    for _ in range(k_buckets):
        r = _r3(rng.uniform(0.12, 0.18))
        keep = [(x, y, LAMP_BUCKET_CLEARANCE_M + r) for x, y in lamp_xy]
        xy = b.circle(r, r + 0.05, keep)
        if xy is None:
            return None
        bucket_list.append(Bucket(position_m=xy, radius_m=r))
    rock_list: list[Rock] = []
    for _ in range(k_rocks):
        r = _r3(rng.uniform(0.05, 0.12))
        xy = b.circle(r, r + 0.02, lamp_keep, hug_wall=bool(rng.random() < 0.3))
        if xy is None:
            return None
        rock_list.append(Rock(position_m=xy, radius_m=r))
    start_keep = [(x, y, 0.6) for x, y in lamp_xy]
    start_xy = b.circle(radius_m, radius_m + 0.1, start_keep, clear_m=0.1)
    if start_xy is None or any(w is None for w in placed_walls):
        return None
    return ArenaConfig(
        name=f"generated-{seed}",
        description=(
            f"Generated from seed {seed}: {plural(k_lamps, 'lamp')},"
            f" {plural(k_buckets, 'bucket')}, {plural(k_rocks, 'rock')},"
            f" {plural(k_walls, 'interior wall')}."
        ),
        size_m=(width, height),
        ambient=room_light,
        lamps=[Lamp(position_m=xy) for xy in lamp_xy],
        buckets=bucket_list,
        rocks=rock_list,
        walls=[w for w in placed_walls if w is not None],
        start=Pose(
            x_m=start_xy[0], y_m=start_xy[1], heading_deg=round(float(rng.uniform(-180, 180)), 1)
        ),
    )


def arena_yaml(arena: ArenaConfig, command: str) -> str:
    """``arena`` as an arena file, headed by the command that made it."""
    import yaml

    data = arena.model_dump(mode="json", exclude_defaults=True)
    data = {"name": data.pop("name"), **data}
    body = yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=100)
    return f"# {command}\n# Valid by construction: see subsume.schema.generate.\n{body}"


def family_seeds(spec: str) -> list[int]:
    """The arena seeds of ``N`` (seeds 0..N-1) or ``N@FIRST`` (FIRST..FIRST+N-1).

    >>> family_seeds("3"), family_seeds("2@10000")
    ([0, 1, 2], [10000, 10001])
    """
    count_text, _, first_text = spec.partition("@")
    try:
        count = int(count_text)
        first = int(first_text) if first_text else 0
    except ValueError:
        count = first = -1
    if count < 1 or first < 0:
        raise UsageError(
            f"'generated:{spec}' is not a family of generated arenas: write generated:N"
            " or generated:N@FIRST (N arenas from seed FIRST)"
        )
    return list(range(first, first + count))
