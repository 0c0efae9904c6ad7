"""Pydantic models of an arena file: boundaries, lamps, buckets, rocks and the start pose.

The arena spans ``(0, 0)`` to ``size_m``, x to the right and y up, headings counter-clockwise
from +x. Units are in the field names; defaults live here and nowhere else.
"""

from __future__ import annotations

import itertools
import math
from typing import Annotated, Any, Literal

from pydantic import BeforeValidator, Field, SerializeAsAny, ValidationError, model_validator
from pydantic_core import InitErrorDetails, PydanticCustomError

from subsume.schema.base import StrictModel, plugin_model
from subsume.schema.mission import MissionConfig
from subsume.schema.team import Placement, RobotEntry

#: A length in an arena: positive and at most 100 m (an arena, not a county).
Positive = Annotated[float, Field(gt=0, le=100)]
#: A coordinate, metres: within 1 km of the origin.
Coordinate = Annotated[float, Field(ge=-1000, le=1000)]
Point = tuple[Coordinate, Coordinate]


class Lamp(StrictModel):
    """A light bulb on a stand. Only the lit lamp shines; its base is a solid, low obstacle."""

    position_m: Point = Field(description="centre of the lamp, metres")
    power: float = Field(
        default=1.0, gt=0, le=1000, description="brightness relative to the reference bulb"
    )
    height_m: float = Field(
        default=0.25, gt=0, le=100, description="height of the bulb above the floor"
    )
    base_radius_m: float = Field(
        default=0.05, ge=0.001, le=10, description="radius of the solid base"
    )
    base_height_m: float = Field(
        default=0.05,
        gt=0,
        le=100,
        description="height of the base; low, so the rangefinders miss it",
    )


class Obstacle(StrictModel):
    """Something solid and immovable on the floor."""

    position_m: Point = Field(description="centre of the obstacle, metres")
    radius_m: float = Field(
        default=0.15, ge=0.001, le=100, description="radius of a round obstacle"
    )
    height_m: float = Field(
        default=0.40, gt=0, le=100, description="only rangefinders below this see it"
    )

    def footprint_radius_m(self) -> float:
        """Radius of the smallest disc around the centre that holds the whole obstacle."""
        return self.radius_m


class Bucket(Obstacle):
    """A tall round bucket: the high rangefinders see it, and touching it is a fault."""


class Rock(Obstacle):
    """A low obstacle the robot gets stuck on: round, or a box turned by ``angle_deg``."""

    shape: Literal["round", "box"] = "round"
    radius_m: float = Field(default=0.08, ge=0.001, le=100, description="radius of a round rock")
    size_m: tuple[Positive, Positive] | None = Field(
        default=None, description="(length, width) of a box rock; only with shape: box"
    )
    angle_deg: float = Field(
        default=0.0, ge=-360, le=360, description="rotation of a box rock, counter-clockwise"
    )
    height_m: float = Field(default=0.06, gt=0, le=100, description="low: under the rangefinders")

    @model_validator(mode="after")
    def _size_matches_shape(self) -> Rock:
        if self.shape == "box" and self.size_m is None:
            raise ValueError("a box rock needs size_m: [length, width]")
        if self.shape == "round" and self.size_m is not None:
            raise ValueError("size_m is only for shape: box; a round rock uses radius_m")
        return self

    def footprint_radius_m(self) -> float:
        if self.size_m is None:
            return self.radius_m
        return 0.5 * math.hypot(*self.size_m)


class Wall(StrictModel):
    """An interior wall: a straight segment, as thick and as tall as given."""

    from_m: Point = Field(description="one end of the wall's centre line, metres")
    to_m: Point = Field(description="the other end, metres")
    height_m: float | None = Field(
        default=None, gt=0, le=100, description="height; null: as tall as the outer walls"
    )
    thickness_m: float = Field(default=0.05, ge=0.001, le=10, description="thickness, metres")

    def length_m(self) -> float:
        """Length of the centre line."""
        return math.dist(self.from_m, self.to_m)


class Tape(StrictModel):
    """A strip of tape on the floor: a polyline through ``points_m``, for line sensors."""

    points_m: list[Point] = Field(min_length=2, description="the centre line, metres")
    width_m: float = Field(default=0.019, gt=0, le=1, description="width of the tape")
    reflectance: float = Field(
        default=0.1, ge=0, le=1, description="0 black to 1 white; the floor is lighter"
    )
    closed: bool = Field(default=False, description="the last point joins the first (a loop)")

    @model_validator(mode="after")
    def _close(self) -> Tape:
        if self.closed and self.points_m[0] != self.points_m[-1]:
            object.__setattr__(self, "points_m", [*self.points_m, self.points_m[0]])
        return self

    def length_m(self) -> float:
        """Length of the centre line."""
        return sum(math.dist(a, b) for a, b in itertools.pairwise(self.points_m))


class Pose(StrictModel):
    """Where the robot starts."""

    x_m: float = Field(default=0.3, ge=-1000, le=1000)
    y_m: float = Field(default=0.3, ge=-1000, le=1000)
    heading_deg: float = Field(
        default=0.0, ge=-360, le=360, description="counter-clockwise from +x"
    )


class Randomise(StrictModel):
    """Per-seed variation of the arena, drawn from the run's seeded RNG."""

    positions_m: float = Field(
        default=0.0,
        ge=0,
        le=100,
        description="move every lamp, bucket and rock by up to this much in x and y",
    )
    start_heading: bool = Field(default=False, description="start at a random heading")


MissionConfigField = Annotated[
    SerializeAsAny[MissionConfig], BeforeValidator(plugin_model("MISSIONS", "type"))
]


def _default_mission() -> MissionConfig:
    # By name through the registry: config stays below every mission that plugs into it.
    from subsume.schema.plugins import MISSIONS

    return MISSIONS.resolve("lamps").model_validate({})


class ArenaConfig(StrictModel):
    """A whole arena file."""

    name: str = Field(description="the arena's name")
    description: str = ""
    plugins: list[str] = Field(
        default_factory=list,
        description="modules to import first, so that a mission they register can be named",
    )
    size_m: tuple[Positive, Positive] = Field(
        default=(3.0, 3.0), description="(width, height); walls stand on all four edges"
    )
    wall_height_m: float = Field(
        default=0.15,
        gt=0,
        le=100,
        description="low by default, so rangefinders mounted higher do not see walls",
    )
    ambient: float = Field(
        default=0.15, ge=0, le=1000, description="ambient light, in calibrated light units"
    )
    shadows: bool = Field(default=True, description="buckets taller than a bulb block its light")
    lamps: list[Lamp] = Field(min_length=1, description="the bulbs; one is lit at a time")
    first_lamp: int = Field(
        default=0, ge=0, le=100_000, description="index of the lamp lit at the start"
    )
    next_lamp: Literal["sequential", "random", "nearest", "farthest"] = Field(
        default="sequential",
        description=(
            "which lamp lights once the lit one is reached: the next index, a random other one,"
            " or the nearest or farthest of those not yet lit this round"
        ),
    )
    reach_radius_m: float = Field(
        default=0.25,
        gt=0,
        le=100,
        description="the bulb is reached when the robot's centre is this close",
    )
    buckets: list[Bucket] = Field(default_factory=list)
    rocks: list[Rock] = Field(default_factory=list)
    walls: list[Wall] = Field(
        default_factory=list, description="interior walls, besides the four outer ones"
    )
    tape: list[Tape] = Field(default_factory=list, description="tape lines on the floor")
    floor_reflectance: float = Field(
        default=0.8, ge=0, le=1, description="reflectance of the bare floor, 0 black to 1 white"
    )
    start: Pose = Field(default_factory=Pose)
    randomise: Randomise = Field(default_factory=Randomise)
    mission: MissionConfigField = Field(
        default_factory=_default_mission,
        description="what a run in this arena scores (default: robot4's lamps mission)",
    )
    end_after_bulbs: int | None = Field(
        default=None,
        ge=1,
        le=1_000_000_000,
        description="the episode may end once this many bulbs have been reached",
    )
    robots: list[RobotEntry] = Field(
        default_factory=list,
        description="the robots this arena places, for a team run (subsume run --arena FILE)",
    )
    placement: Placement = Field(
        default_factory=Placement, description="how robots without a pose are placed"
    )

    @model_validator(mode="after")
    def _geometry_is_consistent(self) -> ArenaConfig:
        problems: list[InitErrorDetails] = []

        def problem(loc: tuple[str | int, ...], value: object, message: str) -> None:
            # Raised as one ValidationError so each problem keeps its own field path, and so
            # its own line number when the file is loaded by the line-aware loader.
            problems.append(
                InitErrorDetails(
                    type=PydanticCustomError("arena", "{message}", {"message": message}),
                    loc=loc,
                    input=value,
                )
            )

        width, height = self.size_m
        placed: list[tuple[str, int, Point]] = [
            *(("lamps", i, lamp.position_m) for i, lamp in enumerate(self.lamps)),
            *(("buckets", i, b.position_m) for i, b in enumerate(self.buckets)),
            *(("rocks", i, r.position_m) for i, r in enumerate(self.rocks)),
        ]
        for group, i, (x, y) in placed:
            if not (0.0 < x < width and 0.0 < y < height):
                problem(
                    (group, i, "position_m"),
                    [x, y],
                    f"({x:g}, {y:g}) is outside the {width:g} m x {height:g} m arena",
                )
        for i, wall in enumerate(self.walls):
            for end in ("from_m", "to_m"):
                x, y = getattr(wall, end)
                if not (0.0 <= x <= width and 0.0 <= y <= height):
                    problem(
                        ("walls", i, end),
                        [x, y],
                        f"({x:g}, {y:g}) is outside the {width:g} m x {height:g} m arena",
                    )
            if wall.length_m() == 0.0:
                problem(("walls", i, "to_m"), list(wall.to_m), "a wall needs two different ends")
        if not (0.0 < self.start.x_m < width and 0.0 < self.start.y_m < height):
            problem(
                ("start",),
                [self.start.x_m, self.start.y_m],
                f"the start ({self.start.x_m:g}, {self.start.y_m:g}) is outside the"
                f" {width:g} m x {height:g} m arena",
            )
        if self.first_lamp >= len(self.lamps):
            problem(
                ("first_lamp",),
                self.first_lamp,
                f"first_lamp is {self.first_lamp} but there are {len(self.lamps)} lamps"
                f" (indices 0 to {len(self.lamps) - 1})",
            )
        for i, lamp in enumerate(self.lamps):
            if lamp.base_radius_m >= self.reach_radius_m:
                problem(
                    ("lamps", i, "base_radius_m"),
                    lamp.base_radius_m,
                    f"the base ({lamp.base_radius_m:g} m) is as wide as reach_radius_m"
                    f" ({self.reach_radius_m:g} m), so the bulb could never be reached",
                )
        for i, entry in enumerate(self.robots):
            if entry.pose is not None and entry.count != 1:
                problem(
                    ("robots", i, "pose"),
                    entry.count,
                    f"a pose places one robot, but count is {entry.count}: drop the pose"
                    " (the placement finds room) or make count 1",
                )
        if problems:
            raise ValidationError.from_exception_data(type(self).__name__, problems)
        return self


def arena_schema() -> dict[str, Any]:
    """The JSON Schema of arena files, with every mission known now."""
    from pydantic import create_model

    from subsume.schema.base import closed_union

    model = create_model(
        "ArenaConfig",
        __base__=ArenaConfig,
        mission=(closed_union("MISSIONS", "type"), Field(default_factory=_default_mission)),
    )
    return model.model_json_schema()
