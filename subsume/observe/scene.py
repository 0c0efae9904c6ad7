"""A run's scene for 3-D viewers (Rerun, Foxglove): the arena as solids, and sensor rays.

Both exporters draw the same scene from this: the walls as segments with a height, lamps,
buckets and round rocks as cylinders, box rocks as boxes, and each direction-finding sensor
(rangefinders, light sensors) as a ray from the edge of the body along its angle, in the
robot's frame (x forward, y left). Colours match ``subsume plot``.

>>> rays = sensor_rays({"range": {"kind": "rangefinder", "count": 1, "angles_deg": [20]}})
>>> rays[0].signal, rays[0].index, round(rays[0].angle_rad, 3), rays[0].kind
('range', 0, 0.349, 'range')
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from subsume.observe.trace_data import Arena

__all__ = [
    "BOX_ROCK",
    "Cylinder",
    "ExportCounts",
    "Ray",
    "Solid",
    "WallSegment",
    "arena_solids",
    "ray_segment",
    "sensor_rays",
    "takeover_reason",
]

WALL_COLOUR = "#555555"
BUCKET_COLOUR = "#9ecae1"
ROCK_COLOUR = "#a68a64"
LAMP_COLOUR = "#d9d9d9"
LIT_COLOUR = "#ffd700"
BOX_ROCK = "box"
#: How long a light sensor's ray is drawn at full reading (1.0), metres.
LIGHT_RAY_M = 0.3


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
    """One sensor's direction: ``signal[index]`` points ``angle_rad`` left of the heading."""

    signal: str
    index: int
    angle_rad: float
    #: ``range``: the reading is a distance, metres; ``light``: a brightness in 0..1.
    kind: str
    height_m: float
    #: A rangefinder's out-of-range reading (nothing seen), metres.
    max_m: float = math.inf


def sensor_rays(sensors: dict[str, Any]) -> list[Ray]:
    """Every ray of the sensors in ``config["sensors"]`` (as in a trace header)."""
    out: list[Ray] = []
    for name, cfg in sensors.items():
        kind = cfg.get("kind")
        if kind not in ("rangefinder", "light"):
            continue
        height = float(cfg.get("mount_height_m", 0.1))
        max_m = float((cfg.get("calibration") or {}).get("max_m", math.inf))
        for j, angle in enumerate(cfg.get("angles_deg") or []):
            out.append(
                Ray(
                    name,
                    j,
                    math.radians(float(angle)),
                    "range" if kind == "rangefinder" else "light",
                    height,
                    max_m if kind == "rangefinder" else math.inf,
                )
            )
    return out


def ray_segment(
    ray: Ray, reading: float, body_radius_m: float
) -> tuple[tuple[float, float, float], tuple[float, float, float]] | None:
    """The ray's segment in the robot's frame for ``reading``; None when there is none."""
    if not math.isfinite(reading):
        return None
    length = reading if ray.kind == "range" else max(reading, 0.0) * LIGHT_RAY_M
    c, s = math.cos(ray.angle_rad), math.sin(ray.angle_rad)
    x0, y0 = body_radius_m * c, body_radius_m * s
    z = ray.height_m
    return ((x0, y0, z), (x0 + length * c, y0 + length * s, z))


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
