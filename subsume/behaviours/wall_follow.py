"""Wall following: keep a wall at a steady distance on one side, and leave it now and then.

Input slot ``range``: rangefinders with one sensor looking to each side (ahead and out, at
about 45 to 90 degrees) and one straight ahead. The behaviour takes up a wall when a side
sensor reads nearer than ``acquire_m`` (the nearer side, for ``side: either``), then steers
to hold that reading at ``target_m`` with proportional control of raw powers:

- a wall ahead nearer than ``front_m`` (an inside corner) turns it away from the wall;
- the wall lost (the side reads beyond ``lose_m``, an outside corner or a doorway) makes it
  arc toward the wall's side for up to ``search_s``, then it releases;
- after following one wall for a random time within ``follow_s`` it turns away from the wall
  for a random time within ``leave_turn_s`` and ignores walls for ``ignore_s``: the layers
  below get the robot into the middle of the room, and it finds another wall later.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Mapping
from typing import Literal

from pydantic import BaseModel, Field, model_validator

from subsume.core.behaviour import DISTANCES, Behaviour, SignalInfo, expect_indices, expect_unit
from subsume.core.registry import register
from subsume.schema.base import StrictModel
from subsume.text import plural

Side = Literal["left", "right"]


class WallFollowParams(StrictModel):
    side: Literal["left", "right", "either"] = Field(
        "either", description="which wall to follow; either: the nearer one when taking it up"
    )
    left_sensor: int = Field(0, ge=0, description="index of the sensor looking to the left")
    front_sensor: int = Field(1, ge=0, description="index of the sensor looking ahead")
    right_sensor: int = Field(2, ge=0, description="index of the sensor looking to the right")
    target_m: float = Field(0.25, gt=0, description="the side reading to hold, metres")
    acquire_m: float = Field(0.40, gt=0, description="a side reading nearer than this: follow")
    lose_m: float = Field(0.60, gt=0, description="a side reading beyond this: the wall is lost")
    front_m: float = Field(0.30, gt=0, description="a wall ahead nearer than this: turn away")
    cruise_power: float = Field(0.6, gt=0, le=1, description="power of both wheels on target")
    gain_per_m: float = Field(3.0, ge=0, description="steering power per metre of error")
    max_steer: float = Field(0.4, ge=0, le=1, description="most steering power either way")
    corner_turn: float = Field(0.5, gt=0, le=1, description="spin power at an inside corner")
    search_inner_power: float = Field(
        0.2, ge=-1, le=1, description="inner wheel's power while arcing to find a lost wall"
    )
    search_s: float = Field(2.0, ge=0, description="arc toward a lost wall for this long, seconds")
    follow_s: tuple[float, float] = Field(
        (15.0, 40.0), description="shortest and longest time on one wall, seconds"
    )
    leave_turn_s: tuple[float, float] = Field(
        (0.5, 1.2), description="shortest and longest turn away when leaving a wall, seconds"
    )
    ignore_s: float = Field(4.0, ge=0, description="after leaving, ignore walls this long")

    @model_validator(mode="after")
    def _consistent(self) -> WallFollowParams:
        if not self.target_m < self.acquire_m <= self.lose_m:
            raise ValueError("need target_m < acquire_m <= lose_m")
        for name in ("follow_s", "leave_turn_s"):
            lo, hi = getattr(self, name)
            if not 0 < lo <= hi:
                raise ValueError(f"{name} must be (min, max) with 0 < min <= max")
        return self


@register("wall_follow")
class WallFollow(Behaviour[WallFollowParams]):
    """Proposes raw powers while it has a wall; releases in open space."""

    Params = WallFollowParams
    INPUTS = ("range",)

    @classmethod
    def check_inputs(
        cls, params: BaseModel, inputs: Mapping[str, SignalInfo]
    ) -> list[tuple[tuple[str | int, ...], str]]:
        problems = expect_unit("range", inputs, "m", DISTANCES)
        if problems:
            return problems
        indices = [
            (("params", field), getattr(params, field, 0))
            for field in ("left_sensor", "front_sensor", "right_sensor")
        ]
        return expect_indices("range", inputs, indices, "rangefinders")

    def setup(self) -> None:
        p = self.params
        self.p = p
        #: The side of the wall being followed, or None.
        self.wall: Side | None = None

    def pick_wall(self, readings: tuple[float, ...]) -> Side | None:
        """The wall to take up from these readings, or None when no side wall is near."""
        p = self.p
        left, right = readings[p.left_sensor], readings[p.right_sensor]
        if p.side == "left":
            return "left" if left < p.acquire_m else None
        if p.side == "right":
            return "right" if right < p.acquire_m else None
        if min(left, right) >= p.acquire_m:
            return None
        return "left" if left <= right else "right"

    def steer(self, side: Side, readings: tuple[float, ...]) -> tuple[float, float]:
        """Powers that hold ``side``'s reading at ``target_m``, or turn from a wall ahead."""
        p = self.p
        toward = 1.0 if side == "left" else -1.0
        if readings[p.front_sensor] < p.front_m:
            return (toward * p.corner_turn, -toward * p.corner_turn)
        distance = readings[p.left_sensor if side == "left" else p.right_sensor]
        steer = max(-p.max_steer, min(p.max_steer, p.gain_per_m * (distance - p.target_m)))
        # Positive steer turns toward the wall: the wheel on the wall's side slows down.
        left = p.cruise_power - toward * steer
        right = p.cruise_power + toward * steer
        return (max(-1.0, min(1.0, left)), max(-1.0, min(1.0, right)))

    def search(self, side: Side) -> tuple[float, float]:
        """An arc toward the lost wall's side."""
        p = self.p
        inner, outer = p.search_inner_power, p.cruise_power
        return (inner, outer) if side == "left" else (outer, inner)

    def away(self, side: Side) -> tuple[float, float]:
        """A spin away from the wall on ``side``."""
        turn = self.p.corner_turn
        return (turn, -turn) if side == "left" else (-turn, turn)

    async def run(self) -> None:
        p = self.p
        rng = self.inputs.range
        count = len(rng.value)
        for index in (p.left_sensor, p.front_sensor, p.right_sensor):
            if index >= count:
                raise ValueError(
                    f"sensor index {index} is out of range for {plural(count, 'rangefinder')}"
                )
        loop = asyncio.get_running_loop()
        ignore_until = -math.inf
        leave_at = math.inf
        lost_since = math.inf
        while True:
            readings = await rng.next()
            now = loop.time()
            side = self.wall
            if side is None:
                if now < ignore_until:
                    continue
                side = self.pick_wall(readings)
                if side is None:
                    continue
                self.wall = side
                leave_at = now + self.rng.uniform(*p.follow_s)
                lost_since = math.inf
            if now >= leave_at:
                self.propose(self.away(side))
                await asyncio.sleep(self.rng.uniform(*p.leave_turn_s))
                self.release()
                self.wall = None
                ignore_until = loop.time() + p.ignore_s
                continue
            distance = readings[p.left_sensor if side == "left" else p.right_sensor]
            if distance > p.lose_m and readings[p.front_sensor] >= p.front_m:
                lost_since = min(lost_since, now)
                if now - lost_since >= p.search_s:
                    self.release()
                    self.wall = None
                else:
                    self.propose(self.search(side))
                continue
            lost_since = math.inf
            self.propose(self.steer(side, readings))
