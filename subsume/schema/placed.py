"""The arena as placed for one run: where everything ended up for the run's seed.

One representation in both directions: the simulator builds a :class:`PlacedArena` and writes
:meth:`PlacedArena.to_json` into the trace header (``header["backend"]["arena"]``); every
view reads it back with :meth:`PlacedArena.from_json`.

>>> arena = PlacedArena.from_json({"name": "a", "size_m": [3, 3], "lamps": [], "walls": []})
>>> arena.to_json()["size_m"]
[3.0, 3.0]
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

__all__ = ["PlacedArena", "PlacedBucket", "PlacedLamp", "PlacedRock", "PlacedTape", "PlacedWall"]

Point = tuple[float, float]


def _xy(v: Sequence[float]) -> Point:
    return (float(v[0]), float(v[1]))


@dataclass(frozen=True)
class PlacedWall:
    """An outer wall (on the floor's edge, no thickness given) or an interior one."""

    from_m: Point
    to_m: Point
    height_m: float
    thickness_m: float | None = None

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "from_m": list(self.from_m),
            "to_m": list(self.to_m),
            "height_m": self.height_m,
        }
        if self.thickness_m is not None:
            out["thickness_m"] = self.thickness_m
        return out


@dataclass(frozen=True)
class PlacedLamp:
    position_m: Point
    base_radius_m: float
    height_m: float
    power: float

    def to_json(self) -> dict[str, Any]:
        return {
            "position_m": list(self.position_m),
            "base_radius_m": self.base_radius_m,
            "height_m": self.height_m,
            "power": self.power,
        }


@dataclass(frozen=True)
class PlacedBucket:
    position_m: Point
    radius_m: float
    height_m: float

    def to_json(self) -> dict[str, Any]:
        return {
            "position_m": list(self.position_m),
            "radius_m": self.radius_m,
            "height_m": self.height_m,
        }


@dataclass(frozen=True)
class PlacedRock:
    """A ``round`` rock has ``radius_m``; a ``box`` rock has ``size_m`` and ``angle_deg``."""

    shape: str
    position_m: Point
    height_m: float
    radius_m: float | None = None
    size_m: Point | None = None
    angle_deg: float = 0.0

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"shape": self.shape, "position_m": list(self.position_m)}
        if self.size_m is None:
            out["radius_m"] = self.radius_m
        else:
            out["size_m"] = list(self.size_m)
            out["angle_deg"] = self.angle_deg
        out["height_m"] = self.height_m
        return out


@dataclass(frozen=True)
class PlacedTape:
    points_m: tuple[Point, ...]
    width_m: float

    def to_json(self) -> dict[str, Any]:
        return {"points_m": [list(p) for p in self.points_m], "width_m": self.width_m}


@dataclass(frozen=True)
class PlacedArena:
    """The arena as placed for the run's seed."""

    name: str
    size_m: Point
    ambient: float
    reach_radius_m: float
    walls: tuple[PlacedWall, ...]
    lamps: tuple[PlacedLamp, ...]
    buckets: tuple[PlacedBucket, ...]
    rocks: tuple[PlacedRock, ...]
    tape: tuple[PlacedTape, ...]
    #: The start pose ``(x_m, y_m, heading_rad)``.
    start: tuple[float, float, float]
    #: The lamp lit at the start (index into ``lamps``), or None.
    lit_lamp: int | None
    #: The dictionary it was read from, as written (empty when built here).
    raw: dict[str, Any] = field(repr=False, default_factory=dict, compare=False)

    def to_json(self) -> dict[str, Any]:
        """Plain JSON-ready types, as the trace header holds them."""
        x, y, heading = self.start
        return {
            "name": self.name,
            "size_m": list(self.size_m),
            "ambient": self.ambient,
            "reach_radius_m": self.reach_radius_m,
            "walls": [w.to_json() for w in self.walls],
            "lamps": [lp.to_json() for lp in self.lamps],
            "buckets": [b.to_json() for b in self.buckets],
            "rocks": [r.to_json() for r in self.rocks],
            "tape": [t.to_json() for t in self.tape],
            "start": {"x_m": x, "y_m": y, "heading_rad": heading},
            "lit_lamp": self.lit_lamp,
        }

    @classmethod
    def from_json(cls, arena: dict[str, Any]) -> PlacedArena:
        """Read ``header["backend"]["arena"]``; raises KeyError/TypeError if malformed.

        Traces written before a field existed read with its default (no tape, no lit lamp).
        """
        start = arena.get("start") or {}
        lit = arena.get("lit_lamp")
        return cls(
            name=str(arena.get("name", "")),
            size_m=_xy(arena["size_m"]),
            ambient=float(arena.get("ambient", 0.0)),
            reach_radius_m=float(arena.get("reach_radius_m", 0.0)),
            walls=tuple(
                PlacedWall(
                    _xy(w["from_m"]),
                    _xy(w["to_m"]),
                    float(w.get("height_m", 0.0)),
                    None if w.get("thickness_m") is None else float(w["thickness_m"]),
                )
                for w in arena.get("walls", [])
            ),
            lamps=tuple(
                PlacedLamp(
                    _xy(lp["position_m"]),
                    float(lp.get("base_radius_m", 0.05)),
                    float(lp.get("height_m", 0.0)),
                    float(lp.get("power", 1.0)),
                )
                for lp in arena.get("lamps", [])
            ),
            buckets=tuple(
                PlacedBucket(
                    _xy(b["position_m"]), float(b["radius_m"]), float(b.get("height_m", 0.0))
                )
                for b in arena.get("buckets", [])
            ),
            rocks=tuple(
                PlacedRock(
                    shape=str(r.get("shape", "round")),
                    position_m=_xy(r["position_m"]),
                    height_m=float(r.get("height_m", 0.0)),
                    radius_m=None if r.get("radius_m") is None else float(r["radius_m"]),
                    size_m=None if r.get("size_m") is None else _xy(r["size_m"]),
                    angle_deg=float(r.get("angle_deg", 0.0)),
                )
                for r in arena.get("rocks", [])
            ),
            tape=tuple(
                PlacedTape(tuple(_xy(p) for p in t["points_m"]), float(t.get("width_m", 0.019)))
                for t in arena.get("tape") or []
            ),
            start=(
                float(start.get("x_m", 0.0)),
                float(start.get("y_m", 0.0)),
                float(start.get("heading_rad", 0.0)),
            ),
            lit_lamp=None if lit is None else int(lit),
            raw=arena,
        )
