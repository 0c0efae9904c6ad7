"""Pydantic models of the robots an arena places (``robots:`` and ``placement:``).

An arena file that lists robots is run as a team with ``subsume run --arena ARENA``: every
entry names a robot file (relative to the arena file) and how many of it to place, each at
its ``pose`` or, without one, where the arena's seeded placement finds room. A robot file
stays valid alone; an arena without ``robots:`` is what it always was.
"""

from __future__ import annotations

from pydantic import Field

from subsume.schema.base import StrictModel

__all__ = ["PlacedPose", "Placement", "RobotEntry"]


class PlacedPose(StrictModel):
    """Where one robot starts."""

    x_m: float = Field(ge=-1000, le=1000)
    y_m: float = Field(ge=-1000, le=1000)
    heading_deg: float = Field(
        default=0.0, ge=-360, le=360, description="counter-clockwise from +x"
    )


class RobotEntry(StrictModel):
    """One line of ``robots:``: a robot file, how many, and where."""

    file: str = Field(description="robot file, relative to the arena file")
    count: int = Field(default=1, ge=1, le=10_000, description="how many robots of this file")
    name: str | None = Field(
        default=None,
        pattern=r"^[A-Za-z_][A-Za-z0-9_]*$",
        description="the robot's name (default: the robot file's robot:); with count > 1,"
        " the robots are NAME_1 ... NAME_N",
    )
    pose: PlacedPose | None = Field(
        default=None, description="where it starts (only with count: 1); null: placed at random"
    )


class Placement(StrictModel):
    """How the arena places the robots without a pose."""

    clearance_m: float = Field(
        default=0.05, ge=0, le=10, description="free space kept around every placed robot"
    )
    attempts: int = Field(
        default=200, ge=1, le=100_000, description="random tries per robot before giving up"
    )
    robot_height_m: float = Field(
        default=0.40,
        gt=0,
        le=100,
        description="how tall a robot is to other robots' sensors: a ray mounted lower sees it",
    )
