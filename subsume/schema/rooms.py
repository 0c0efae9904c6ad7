"""Room classes: generated arenas beyond the open rooms, for robots tuned on more than one
kind of room (``subsume arena generate --class NAME``, ``batch --arena generated:NAME:N``).

Each class draws the room's layout from the seed, then places lamps, buckets and rocks with
the open rooms' builder, and obeys the same three rules (:func:`~subsume.schema.generate.
arena_problems`: every gap passable or closed for the robot, every lamp reachable, none
enclosed by buckets).

* ``open``: today's rooms, 3-5 m, 0-2 short interior walls.
* ``rooms``: two or three rooms side by side, joined by one doorway in each dividing wall;
  the start in the first room, a lamp in the last; half of them with walls as low as an open
  room's (a bulb shines over them), half with walls 0.5 m tall.
* ``corridor_l``, ``corridor_u``: an L- or U-shaped corridor 0.7-1.2 m wide with walls
  0.5 m tall; the start at one end, the lamps along it and at the far end.
* ``large``: 5-8 m sides, 1-3 lamps far from the start, some of them dim.
* ``dim``: 3.5-5 m, lamps of 0.35-0.7 the reference bulb's power in a brighter room.
* ``crowded``: about 5 x 3.5 m with three to five interior walls and more obstacles.
* ``ring``: a lamp inside a ring of buckets with one gap, 0.5-0.9 m wide, lit first; one or
  two more outside.
* ``grid``: buckets on a square grid, 0.95-1.2 m apart, lamps between them.
* ``pockets``: three-sided wall pockets (dead ends) along the walls, besides the lamps.

>>> from subsume.schema.generate import arena_problems
>>> arena = generate_room("corridor_l", 3)
>>> arena_problems(arena), arena.name
([], 'generated-corridor_l-3')
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from subsume.errors import UsageError
from subsume.schema.arena import ArenaConfig, Bucket, Lamp, Pose, Rock, Wall
from subsume.schema.generate import (
    CLOSED_MARGIN_M,
    LAMP_BUCKET_CLEARANCE_M,
    LAMP_OBSTACLE_CLEARANCE_M,
    LAMP_SPACING_M,
    LAMP_WALL_CLEARANCE_M,
    PASS_MARGIN_M,
    ROBOT_RADIUS_M,
    Ranges,
    _Builder,
    _r3,
    arena_problems,
    generate_arena,
)
from subsume.text import plural

__all__ = ["ROOM_CLASSES", "generate_room"]

#: A region of the room, ``(x0, y0, x1, y1)``, metres.
Region = tuple[float, float, float, float]


@dataclass
class _Layout:
    """What a class decides before anything is placed: the room, its walls, where the
    start and the lamps go."""

    size_m: tuple[float, float]
    walls: list[Wall]
    start: Region
    lamps: list[Region]
    buckets: int = 0
    rocks: int = 0
    ambient: float = 0.15
    lamp_power: tuple[float, float] = (1.0, 1.0)
    #: Where buckets and rocks may stand (None: anywhere in the room).
    obstacle_regions: list[Region] | None = None
    #: The outer walls' height (and the interior walls', which stand as tall): the default
    #: 0.15 m is under robot4's rangefinders and its bulbs, 0.5 m is seen and casts shadows.
    wall_height_m: float = 0.15
    fixed_buckets: list[Bucket] | None = None


def _wall(a: tuple[float, float], b: tuple[float, float]) -> Wall:
    return Wall(from_m=(_r3(a[0]), _r3(a[1])), to_m=(_r3(b[0]), _r3(b[1])))


def _rooms(rng: np.random.Generator, radius_m: float) -> _Layout:
    k = int(rng.integers(2, 4))
    width = _r3(rng.uniform(2.0 * k, 2.4 * k))
    height = _r3(rng.uniform(3.0, 4.5))
    walls: list[Wall] = []
    xs = [width * i / k for i in range(1, k)]
    for x in xs:
        door = float(rng.uniform(2 * radius_m + PASS_MARGIN_M + 0.15, 0.9))
        y0 = float(rng.uniform(0.5, height - 0.5 - door))
        walls += [_wall((x, 0.0), (x, y0)), _wall((x, y0 + door), (x, height))]
    first = (0.0, 0.0, xs[0], height)
    last = (xs[-1], 0.0, width, height)
    middle = [(a, 0.0, b, height) for a, b in itertools.pairwise(xs)]
    lamps = [last, *middle, last][: int(rng.integers(1, 4))]
    return _Layout(
        (width, height),
        walls,
        first,
        lamps,
        buckets=int(rng.integers(1, 2 + k)),
        rocks=int(rng.integers(1, 2 + k)),
        ambient=_r3(rng.uniform(0.08, 0.22)),
        # Half the houses have low walls that a bulb shines over, half tall ones.
        wall_height_m=0.5 if rng.random() < 0.5 else 0.15,
    )


def _corridor(rng: np.random.Generator, turns: int) -> _Layout:
    c = float(rng.uniform(0.7, 1.2))  # the corridor's width
    width = _r3(rng.uniform(3.0, 5.0))
    height = _r3(rng.uniform(3.0, 5.0)) if turns == 1 else _r3(rng.uniform(3.2, 5.0))
    inner_x = width - c
    walls = [_wall((0.0, c), (inner_x, c))]
    if turns == 1:
        walls.append(_wall((inner_x, c), (inner_x, height)))
        far: Region = (inner_x, height - 1.0, width, height)
        along: Region = (inner_x, c, width, height)
        bands = [(0.0, 0.0, width, c), along]
    else:
        top = height - c
        walls += [_wall((inner_x, c), (inner_x, top)), _wall((inner_x, top), (0.0, top))]
        far = (0.0, top, 1.0, height)
        along = (inner_x, c, width, top)
        bands = [(0.0, 0.0, width, c), along, (0.0, top, width, height)]
    return _Layout(
        (width, height),
        walls,
        (0.0, 0.0, 0.8, c),
        [far, along][: int(rng.integers(1, 3))],
        buckets=int(rng.integers(0, 2)),
        rocks=int(rng.integers(0, 3)),
        ambient=_r3(rng.uniform(0.08, 0.22)),
        obstacle_regions=bands,
        wall_height_m=0.5,
    )


def _large(rng: np.random.Generator) -> _Layout:
    width, height = (_r3(rng.uniform(5.0, 8.0)), _r3(rng.uniform(5.0, 8.0)))
    start: Region = (0.0, 0.0, 1.2, 1.2)
    far: Region = (width / 2, height / 2, width, height)
    return _Layout(
        (width, height),
        [],
        start,
        [far] * int(rng.integers(1, 4)),
        buckets=int(rng.integers(5, 11)),
        rocks=int(rng.integers(4, 9)),
        ambient=_r3(rng.uniform(0.08, 0.2)),
        lamp_power=(0.5, 1.0),
    )


def _dim(rng: np.random.Generator) -> _Layout:
    width, height = (_r3(rng.uniform(3.5, 5.0)), _r3(rng.uniform(3.5, 5.0)))
    whole: Region = (0.0, 0.0, width, height)
    return _Layout(
        (width, height),
        [],
        whole,
        [whole] * int(rng.integers(2, 5)),
        buckets=int(rng.integers(3, 7)),
        rocks=int(rng.integers(2, 6)),
        ambient=_r3(rng.uniform(0.18, 0.3)),
        lamp_power=(0.35, 0.7),
    )


def _crowded(rng: np.random.Generator) -> _Layout | ArenaConfig:
    seed = int(rng.integers(2**31))
    size = (_r3(rng.uniform(4.5, 5.5)), _r3(rng.uniform(3.2, 4.0)))
    return generate_arena(
        seed,
        size_m=size,
        walls=int(rng.integers(3, 6)),
        ranges=Ranges(buckets=(5, 8), rocks=(4, 7), lamps=(2, 4)),
    )


def _ring(rng: np.random.Generator, radius_m: float) -> _Layout:
    width, height = (_r3(rng.uniform(3.5, 5.0)), _r3(rng.uniform(3.5, 5.0)))
    rb = float(rng.uniform(0.12, 0.15))  # bucket radius
    ring = LAMP_BUCKET_CLEARANCE_M + rb + float(rng.uniform(0.02, 0.2))
    margin = ring + rb + 2 * radius_m + PASS_MARGIN_M + 0.1
    cx = float(rng.uniform(margin, width - margin))
    cy = float(rng.uniform(margin, height - margin))
    gap = float(rng.uniform(0.5, 0.9))
    gap_angle = 2 * math.asin(min(1.0, (gap + 2 * rb) / (2 * ring)))
    # Closed gaps between neighbours: at most 2 r - CLOSED_MARGIN_M (and no overlap).
    widest = 2 * math.asin(min(1.0, (2 * rb + 2 * radius_m - CLOSED_MARGIN_M - 0.02) / (2 * ring)))
    intervals = math.ceil((2 * math.pi - gap_angle) / widest)
    step = (2 * math.pi - gap_angle) / intervals
    facing = float(rng.uniform(-math.pi, math.pi))
    buckets = []
    for i in range(intervals + 1):
        a = facing + gap_angle / 2 + i * step
        xy = (_r3(cx + ring * math.cos(a)), _r3(cy + ring * math.sin(a)))
        buckets.append(Bucket(position_m=xy, radius_m=_r3(rb)))
    lamp: Region = (cx - 0.001, cy - 0.001, cx + 0.001, cy + 0.001)
    # The lamp in the ring is lit first; one or two more stand outside it.
    whole: Region = (0.0, 0.0, width, height)
    return _Layout(
        (width, height),
        [],
        whole,
        [lamp] + [whole] * int(rng.integers(1, 3)),
        rocks=int(rng.integers(1, 4)),
        ambient=_r3(rng.uniform(0.08, 0.22)),
        fixed_buckets=buckets,
    )


def _grid(rng: np.random.Generator) -> _Layout:
    width, height = (_r3(rng.uniform(4.0, 5.5)), _r3(rng.uniform(4.0, 5.5)))
    pitch = float(rng.uniform(0.95, 1.2))
    rb = float(rng.uniform(0.12, 0.15))
    nx, ny = int((width - 1.2) // pitch) + 1, int((height - 1.2) // pitch) + 1
    x0 = (width - (nx - 1) * pitch) / 2
    y0 = (height - (ny - 1) * pitch) / 2
    buckets = [
        Bucket(position_m=(_r3(x0 + i * pitch), _r3(y0 + j * pitch)), radius_m=_r3(rb))
        for i in range(nx)
        for j in range(ny)
    ]
    # Lamps at the centres of the grid's cells: as far from the buckets as the grid allows.
    cells = [
        (x0 + (i + 0.5) * pitch, y0 + (j + 0.5) * pitch)
        for i in range(nx - 1)
        for j in range(ny - 1)
    ]
    chosen = rng.permutation(len(cells))[: int(rng.integers(1, 4))]
    lamps: list[Region] = [
        (cells[c][0] - 0.001, cells[c][1] - 0.001, cells[c][0] + 0.001, cells[c][1] + 0.001)
        for c in chosen
    ]
    return _Layout(
        (width, height),
        [],
        (0.0, 0.0, width, height),
        lamps,
        rocks=int(rng.integers(0, 3)),
        ambient=_r3(rng.uniform(0.08, 0.22)),
        fixed_buckets=buckets,
    )


def _pockets(rng: np.random.Generator, radius_m: float) -> _Layout:
    width, height = (_r3(rng.uniform(3.5, 5.0)), _r3(rng.uniform(3.5, 5.0)))
    walls: list[Wall] = []
    taken: list[tuple[int, float, float]] = []
    apart = 2 * radius_m + PASS_MARGIN_M + 0.1  # between two pockets on one side
    for _ in range(int(rng.integers(2, 4))):
        mouth = float(rng.uniform(2 * radius_m + PASS_MARGIN_M + 0.1, 0.8))
        depth = float(rng.uniform(0.5, 0.9))
        side = int(rng.integers(4))
        along = width if side in (0, 1) else height
        # Clear of the corners, where a pocket on the next side could stand.
        lo, hi = 1.5, along - 1.5 - mouth
        if hi <= lo:
            continue
        s = float(rng.uniform(lo, hi))
        e = s + mouth
        if any(k == side and s < b + apart and a < e + apart for k, a, b in taken):
            continue
        taken.append((side, s, e))
        # A pocket: two side walls out from an outer wall and a back wall joining them.
        out = depth if side in (0, 2) else -depth
        base = 0.0 if side in (0, 2) else (height if side == 1 else width)
        if side in (0, 1):
            pts = [(s, base), (s, base + out), (e, base + out), (e, base)]
        else:
            pts = [(base, s), (base + out, s), (base + out, e), (base, e)]
        walls += [_wall(pts[0], pts[1]), _wall(pts[1], pts[2]), _wall(pts[2], pts[3])]
    whole: Region = (0.0, 0.0, width, height)
    return _Layout(
        (width, height),
        walls,
        whole,
        [whole] * int(rng.integers(2, 4)),
        buckets=int(rng.integers(2, 5)),
        rocks=int(rng.integers(1, 4)),
        ambient=_r3(rng.uniform(0.08, 0.22)),
    )


def _open(rng: np.random.Generator) -> ArenaConfig:
    return generate_arena(int(rng.integers(2**31)))


_Class = Callable[[np.random.Generator, float], "_Layout | ArenaConfig"]
#: Every room class by name, and what draws its layout.
ROOM_CLASSES: dict[str, _Class] = {
    "open": lambda rng, r: _open(rng),
    "rooms": _rooms,
    "corridor_l": lambda rng, r: _corridor(rng, 1),
    "corridor_u": lambda rng, r: _corridor(rng, 2),
    "large": lambda rng, r: _large(rng),
    "dim": lambda rng, r: _dim(rng),
    "crowded": lambda rng, r: _crowded(rng),
    "ring": _ring,
    "grid": lambda rng, r: _grid(rng),
    "pockets": _pockets,
}


def generate_room(
    room_class: str, seed: int, *, robot_radius_m: float = ROBOT_RADIUS_M
) -> ArenaConfig:
    """The arena of ``seed`` in ``room_class`` (one of :data:`ROOM_CLASSES`).

    ``open`` is :func:`~subsume.schema.generate.generate_arena` itself: its seeds give the
    arenas they always gave.
    """
    if room_class not in ROOM_CLASSES:
        known = ", ".join(ROOM_CLASSES)
        raise UsageError(f"no room class '{room_class}' (classes: {known})")
    if room_class == "open":
        return generate_arena(seed, robot_radius_m=robot_radius_m)
    tag = sum(map(ord, room_class)) * 7919
    rng = np.random.default_rng([0x500_C1A55, tag, seed & 0xFFFF_FFFF_FFFF_FFFF])
    for _ in range(60):
        drawn = ROOM_CLASSES[room_class](rng, robot_radius_m)
        arena = drawn if isinstance(drawn, ArenaConfig) else _place(rng, drawn, robot_radius_m)
        if arena is not None and not arena_problems(arena, robot_radius_m):
            name = f"generated-{room_class}-{seed}"
            return arena.model_copy(
                update={"name": name, "description": _describe(arena, room_class, seed)}
            )
    raise UsageError(f"no '{room_class}' room fits seed {seed}: try another seed")


def _describe(arena: ArenaConfig, room_class: str, seed: int) -> str:
    return (
        f"Generated room of class {room_class} from seed {seed}:"
        f" {plural(len(arena.lamps), 'lamp')}, {plural(len(arena.buckets), 'bucket')},"
        f" {plural(len(arena.rocks), 'rock')}, {plural(len(arena.walls), 'interior wall')}."
    )


def _in(b: _Builder, region: Region, margin: float) -> tuple[float, float]:
    x0, y0, x1, y1 = region
    lo_x, hi_x = max(x0, margin), min(x1, b.width - margin)
    lo_y, hi_y = max(y0, margin), min(y1, b.height - margin)
    if lo_x >= hi_x or lo_y >= hi_y:
        return (_r3((x0 + x1) / 2), _r3((y0 + y1) / 2))
    return (_r3(b.rng.uniform(lo_x, hi_x)), _r3(b.rng.uniform(lo_y, hi_y)))


def _place(rng: np.random.Generator, layout: _Layout, radius_m: float) -> ArenaConfig | None:
    b = _Builder(rng, layout.size_m, radius_m)
    for w in layout.walls:
        b.shapes.append(("capsule", *w.from_m, *w.to_m, 0.5 * w.thickness_m))
    buckets = list(layout.fixed_buckets or [])
    for bucket in buckets:
        b.shapes.append(("circle", *bucket.position_m, bucket.radius_m))
    lamp_xy: list[tuple[float, float]] = []
    for region in layout.lamps:
        keep = [(x, y, LAMP_SPACING_M) for x, y in lamp_xy]
        xy = _circle_in(b, region, 0.05, LAMP_WALL_CLEARANCE_M, keep)
        if xy is None:
            return None
        lamp_xy.append(xy)
    regions = layout.obstacle_regions or [(0.0, 0.0, *layout.size_m)]
    for _ in range(layout.buckets):
        r = _r3(rng.uniform(0.12, 0.18))
        keep = [(x, y, LAMP_BUCKET_CLEARANCE_M + r) for x, y in lamp_xy]
        region = regions[int(rng.integers(len(regions)))]
        xy = _circle_in(b, region, r, r + 0.05, keep)
        if xy is None:
            return None
        buckets.append(Bucket(position_m=xy, radius_m=r))
    rocks: list[Rock] = []
    lamp_keep = [(x, y, LAMP_OBSTACLE_CLEARANCE_M) for x, y in lamp_xy]
    for _ in range(layout.rocks):
        r = _r3(rng.uniform(0.05, 0.12))
        region = regions[int(rng.integers(len(regions)))]
        xy = _circle_in(b, region, r, r + 0.02, lamp_keep)
        if xy is None:
            return None
        rocks.append(Rock(position_m=xy, radius_m=r))
    start_keep = [(x, y, 0.6) for x, y in lamp_xy]
    start = _circle_in(b, layout.start, radius_m, radius_m + 0.1, start_keep, clear_m=0.1)
    if start is None:
        return None
    lo, hi = layout.lamp_power
    return ArenaConfig(
        name="x",
        size_m=layout.size_m,
        wall_height_m=layout.wall_height_m,
        ambient=layout.ambient,
        lamps=[Lamp(position_m=xy, power=_r3(rng.uniform(lo, hi))) for xy in lamp_xy],
        buckets=buckets,
        rocks=rocks,
        walls=layout.walls,
        start=Pose(x_m=start[0], y_m=start[1], heading_deg=round(float(rng.uniform(-180, 180)), 1)),
    )


def _circle_in(
    b: _Builder,
    region: Region,
    radius_m: float,
    margin: float,
    keep_from: list[tuple[float, float, float]],
    clear_m: float | None = None,
) -> tuple[float, float] | None:
    """A free place for a circle in ``region`` (as :meth:`_Builder.circle`)."""
    from subsume.schema.generate import _gap

    for _ in range(400):
        x, y = _in(b, region, margin)
        if any(math.hypot(x - kx, y - ky) < d for kx, ky, d in keep_from):
            continue
        shape = ("circle", x, y, radius_m)
        if clear_m is not None:
            if all(_gap(shape, s) >= clear_m for s in b.shapes):
                return (x, y)
        elif b.fits(shape):
            b.shapes.append(shape)
            return (x, y)
    return None
