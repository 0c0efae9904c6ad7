"""A run's scene for 3-D viewers (Rerun, Foxglove): the arena as solids, and sensor rays.

Both exporters draw the same scene from this: the walls as segments with a height, lamps,
buckets and round rocks as cylinders, box rocks as boxes, tape on the floor, and every
sensing element that its kind draws (see :mod:`subsume.observe.sensor_views`) as a ray from
its mount on the body, in the robot's frame (x forward, y left). Colours match ``subsume
plot``.

>>> header = {"config": {"body": {"radius_m": 0.1}, "sensors": {"range": {
...     "kind": "rangefinder", "count": 1, "angles_deg": [20]}}}}
>>> ray = sensor_rays(header)[0]
>>> ray.signal, ray.index, round(ray.heading_rad, 3), ray.kind
('range', 0, 0.349, 'range')
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from subsume.observe.trace_data import Arena

__all__ = [
    "BOX_ROCK",
    "EVENT_ERRORS",
    "EVENT_WARNINGS",
    "Cylinder",
    "ExportCounts",
    "Ray",
    "Solid",
    "Tape",
    "WallSegment",
    "arena_solids",
    "arena_tape",
    "ray_segment",
    "sees",
    "sensor_rays",
    "takeover_reason",
]

WALL_COLOUR = "#555555"
BUCKET_COLOUR = "#9ecae1"
ROCK_COLOUR = "#a68a64"
LAMP_COLOUR = "#d9d9d9"
LIT_COLOUR = "#ffd700"
BOX_ROCK = "box"
#: How long a level sensor's ray (a light sensor's) is drawn at its top reading, metres.
LEVEL_RAY_M = 0.3
#: The height of a sensor whose kind names none (``mount_height_m``), metres.
DEFAULT_HEIGHT_M = 0.1
TAPE_COLOUR = "#222222"
#: Event kinds the viewers' logs show as warnings, and as errors; the rest are info.
EVENT_WARNINGS = frozenset({"bucket_contact", "stuck", "link_stale", "link_down", "late_iteration"})
EVENT_ERRORS = frozenset({"behaviour_failed", "watchdog"})


@dataclass(frozen=True)
class ExportCounts:
    """What an export wrote: control iterations, events, changes of winner."""

    iterations: int
    events: int
    takeovers: int


@dataclass(frozen=True)
class WallSegment:
    name: str
    start: tuple[float, float]
    end: tuple[float, float]
    height_m: float


@dataclass(frozen=True)
class Cylinder:
    """A lamp base, a bucket or a round rock, standing on the floor."""

    name: str
    centre: tuple[float, float]
    radius_m: float
    height_m: float
    colour: str


@dataclass(frozen=True)
class Solid:
    """A box rock: centre, footprint ``size_m``, turned by ``angle_rad``, ``height_m`` tall."""

    name: str
    centre: tuple[float, float]
    size_m: tuple[float, float]
    angle_rad: float
    height_m: float
    colour: str


@dataclass(frozen=True)
class Tape:
    """A strip of tape on the floor: a polyline ``width_m`` wide."""

    name: str
    points_m: tuple[tuple[float, float], ...]
    width_m: float


def arena_tape(arena: Arena) -> list[Tape]:
    """The arena's tape lines (none in a trace written before arenas had tape)."""
    return [Tape(f"tape/{j}", t.points_m, t.width_m) for j, t in enumerate(arena.tape)]


def arena_solids(arena: Arena) -> tuple[list[WallSegment], list[Cylinder], list[Solid]]:
    """The arena's walls, cylinders and boxes, named ``walls/0``, ``lamps/1``, ``rocks/2``."""
    walls = [
        WallSegment(f"walls/{j}", w.from_m, w.to_m, max(w.height_m, 0.01))
        for j, w in enumerate(arena.walls)
    ]
    cylinders = [
        Cylinder(
            f"lamps/{j}",
            lamp.position_m,
            lamp.base_radius_m,
            max(lamp.height_m, 0.01),
            LIT_COLOUR if j == arena.lit_lamp else LAMP_COLOUR,
        )
        for j, lamp in enumerate(arena.lamps)
    ]
    cylinders += [
        Cylinder(f"buckets/{j}", b.position_m, b.radius_m, b.height_m, BUCKET_COLOUR)
        for j, b in enumerate(arena.buckets)
    ]
    boxes: list[Solid] = []
    for j, r in enumerate(arena.rocks):
        if r.shape == BOX_ROCK and r.size_m is not None:
            boxes.append(
                Solid(
                    f"rocks/{j}",
                    r.position_m,
                    r.size_m,
                    math.radians(r.angle_deg),
                    r.height_m,
                    ROCK_COLOUR,
                )
            )
        else:
            cylinders.append(
                Cylinder(f"rocks/{j}", r.position_m, r.radius_m or 0.05, r.height_m, ROCK_COLOUR)
            )
    return walls, cylinders, boxes


@dataclass(frozen=True)
class Ray:
    """One sensing element's beam: ``signal[index]``, from its pose on the body."""

    signal: str
    index: int
    #: Where the element sits on the body and where it points (robot frame).
    x_m: float
    y_m: float
    heading_rad: float
    #: ``range``: the reading is the beam's length, metres (``max_m``: nothing seen);
    #: ``level``: a reading within ``0 .. max_m`` drawn up to :data:`LEVEL_RAY_M` long.
    kind: str
    max_m: float
    height_m: float


def sensor_rays(header: dict[str, Any]) -> list[Ray]:
    """Every beam of the trace header's sensors, as their kinds draw them.

    A kind's :class:`~subsume.schema.sensor.SensorView` says where its elements sit and
    whether they cast a beam as long as the reading (rangefinders) or show a level (light
    sensors, drawn as a short ray in their direction); other kinds are not drawn.
    """
    from subsume.observe.sensor_views import sensor_views

    sensors = (header.get("config") or {}).get("sensors") or {}
    out: list[Ray] = []
    for name, view in sensor_views(header).items():
        cfg = sensors.get(name) or {}
        height = float(cfg.get("mount_height_m") or DEFAULT_HEIGHT_M)
        for j, pose in enumerate(view.poses):
            if view.rays is not None:
                kind, reach = "range", float(view.rays[j] if j < len(view.rays) else math.inf)
            elif view.marker == "dot" and view.bar is not None:
                kind, reach = "level", float(view.bar[1])
            else:
                continue
            out.append(Ray(name, j, pose.x_m, pose.y_m, pose.heading_rad, kind, reach, height))
    return out


def ray_segment(
    ray: Ray, reading: float
) -> tuple[tuple[float, float, float], tuple[float, float, float]] | None:
    """The ray's segment in the robot's frame for ``reading``; None when there is none."""
    if not math.isfinite(reading):
        return None
    if ray.kind == "range":
        length = reading
    else:
        length = min(max(reading / ray.max_m, 0.0), 1.0) * LEVEL_RAY_M if ray.max_m else 0.0
    c, s = math.cos(ray.heading_rad), math.sin(ray.heading_rad)
    z = ray.height_m
    return ((ray.x_m, ray.y_m, z), (ray.x_m + length * c, ray.y_m + length * s, z))


def sees(ray: Ray, reading: float) -> bool:
    """Whether a range beam sees something (reads nearer than its reach)."""
    return ray.kind == "range" and reading < ray.max_m - 1e-6


def takeover_reason(
    previous: str | None,
    winner: str | None,
    command: str | None,
    priorities: dict[str, int],
) -> str:
    """One line on why control changed hands from ``previous`` to ``winner``."""
    if winner is None:
        return f"{previous} released: nobody proposes, the motors stop"
    wants = f"{winner} ({priorities.get(winner, '?')}) proposes {command}"
    if previous is None:
        return f"{wants}: nobody was in control"
    if priorities.get(winner, 0) > priorities.get(previous, 0):
        return f"{wants} and suppresses {previous} ({priorities.get(previous, '?')})"
    return f"{previous} released; {wants}, the highest layer proposing"
