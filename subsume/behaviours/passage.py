"""Passage: through a narrow way between two walls, drive on instead of spinning.

Above an avoidance layer that spins away from whatever its two side beams see near, a
corridor or a doorway is a trap: in a passage both beams see a wall, the avoidance spins
until they clear, and turning a little past points the robot at the other wall. This layer
takes over while the robot is in a passage (both side beams nearer than ``narrow_m``) with
nothing dead ahead (the ``ahead`` beam beyond ``ahead_clear_m``), and drives on, arcing
toward the more open side. It lets go when either side is nearer than ``too_close_m`` or
something is ahead: then the layer below spins as before. It also lets go while any of
``side_sensors`` (beams of the ``ahead`` input looking out to the sides) reads nearer than
``side_clear_m``: something beside the robot's shoulder, which beams ahead and out at 30
degrees pass by, and which driving on would graze. With any of them nearer than
``side_near_m`` it drives straight on, without arcing: an arc swings the rear out to the side
it turns from and the front to the side it turns to, and either side may be where that thing
stands (straight on, a round body passes it at the distance it is now).

A wire that silences the avoidance while this layer proposes would cut short a turn the
avoidance has begun: the beams clear before the body does, and the robot drives on beside
the bucket (or a layer above, let through by the wire, arcs into it). With ``yield_to`` (the
names of such layers) and the ``drive`` input (the ``motor`` signal), this layer stays out
while one of them is in control, until it has been for ``yield_s``: a turn away from one
bucket ends sooner, and one that lasts longer is the spin in a passage this layer exists for.
With ``wall_m`` it does not wait beside a wall (a side beam and the beam looking out to that
side both nearer than ``wall_m``; a bucket is too small for both), where a turn away only
points the robot at the next wall.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Mapping

from pydantic import BaseModel, Field, model_validator

from subsume.core.behaviour import (
    DISTANCES,
    Behaviour,
    Moment,
    SignalInfo,
    expect_indices,
    expect_kind,
    expect_unit,
)
from subsume.core.motor import MotorState
from subsume.core.registry import register
from subsume.schema.base import StrictModel


class PassageParams(StrictModel):
    left_sensor: int = Field(0, ge=0, description="index of the side beam on the left (range)")
    right_sensor: int = Field(1, ge=0, description="index of the side beam on the right (range)")
    ahead_sensor: int = Field(0, ge=0, description="index of the beam looking ahead (ahead)")
    narrow_m: float = Field(0.6, gt=0, description="both sides nearer than this: a passage")
    too_close_m: float = Field(
        0.25, gt=0, description="either side nearer than this: let the layer below turn"
    )
    ahead_clear_m: float = Field(
        0.55, gt=0, description="the beam ahead beyond this: nothing in the way"
    )
    side_sensors: list[int] = Field(
        default_factory=list, description="indices of beams looking out to the sides (ahead)"
    )
    side_clear_m: float = Field(
        0.2, gt=0, description="any of side_sensors nearer than this: let go"
    )
    side_near_m: float | None = Field(
        None, gt=0, description="any of side_sensors nearer than this: straight on, no arcs"
    )
    yield_to: list[str] = Field(
        default_factory=list,
        description="layers whose turn this one lets finish while they are in control (drive)",
    )
    yield_s: float = Field(
        1.5, gt=0, description="how long a yield_to layer in control keeps this one out, seconds"
    )
    wall_m: float | None = Field(
        None,
        gt=0,
        description="a side beam and side_sensors' beam on that side both nearer: a wall, no yield",
    )
    balance_m: float = Field(
        0.05, ge=0, description="arc toward the more open side when the sides differ by more"
    )
    forward_move: str = "forward"
    arc_left_move: str = "arc_left"
    arc_right_move: str = "arc_right"

    @model_validator(mode="after")
    def _order(self) -> PassageParams:
        if self.too_close_m >= self.narrow_m:
            raise ValueError("too_close_m must be less than narrow_m")
        if self.wall_m is not None and len(self.side_sensors) != 2:
            raise ValueError("wall_m needs side_sensors [left, right]")
        return self


@register("passage")
class Passage(Behaviour[PassageParams]):
    """Drives on through a corridor or a doorway, where a spinning avoidance gets stuck."""

    Params = PassageParams
    INPUTS = ("range", "ahead")
    OPTIONAL_INPUTS = ("drive",)
    MOVE_FIELDS = ("forward_move", "arc_left_move", "arc_right_move")

    @classmethod
    def check_inputs(
        cls, params: BaseModel, inputs: Mapping[str, SignalInfo]
    ) -> list[tuple[tuple[str | int, ...], str]]:
        problems = expect_unit("range", inputs, "m", DISTANCES)
        problems += expect_unit("ahead", inputs, "m", DISTANCES)
        if "drive" in inputs:
            problems += expect_kind("drive", inputs, "motor")
        elif getattr(params, "yield_to", []):
            problems.append((("params", "yield_to"), "yield_to needs the drive input (motor)"))
        if problems:
            return problems
        sides = [
            (("params", field), getattr(params, field, 0))
            for field in ("left_sensor", "right_sensor")
        ]
        ahead: list[tuple[tuple[str | int, ...], int]] = [
            (("params", "ahead_sensor"), getattr(params, "ahead_sensor", 0))
        ]
        ahead += [
            (("params", "side_sensors", j), index)
            for j, index in enumerate(getattr(params, "side_sensors", []))
        ]
        return expect_indices("range", inputs, sides, "rangefinders") + expect_indices(
            "ahead", inputs, ahead, "rangefinders"
        )

    @classmethod
    def explain(cls, params: PassageParams, moment: Moment) -> str:
        sides, ahead = moment.inputs.get("range"), moment.inputs.get("ahead")
        if not isinstance(sides, list | tuple) or not isinstance(ahead, list | tuple):
            return ""
        left, right = float(sides[params.left_sensor]), float(sides[params.right_sensor])
        front = float(ahead[params.ahead_sensor])
        beside = min((float(ahead[j]) for j in params.side_sensors), default=math.inf)
        seen = f"left {left:.3f} m, right {right:.3f} m, ahead {front:.3f} m"
        if moment.proposal is not None:
            if params.side_near_m is not None and beside < params.side_near_m:
                return (
                    f"{seen}, beside {beside:.3f} m: under side_near_m {params.side_near_m:g} m,"
                    " straight on"
                )
            return (
                f"{seen}: a passage (both sides under narrow_m {params.narrow_m:g} m), driving on"
            )
        if front <= params.ahead_clear_m:
            return f"{seen}: something ahead (within ahead_clear_m {params.ahead_clear_m:g} m)"
        if min(left, right) < params.too_close_m:
            return f"{seen}: a side under too_close_m {params.too_close_m:g} m, letting go"
        if beside < params.side_clear_m:
            return f"{seen}, beside {beside:.3f} m: under side_clear_m {params.side_clear_m:g} m"
        if max(left, right) < params.narrow_m and params.yield_to:
            # The drive signal is not recorded: a passage not taken is a yield_to layer's turn.
            layers = " or ".join(params.yield_to)
            return f"{seen}: a passage, but {layers} is turning: up to yield_s {params.yield_s:g} s"
        return f"{seen}: not a passage"

    def decide(self, sides: tuple[float, ...], ahead: tuple[float, ...]) -> str | None:
        """The move for these readings, or None when this is no passage to drive through."""
        p = self.params
        left, right = sides[p.left_sensor], sides[p.right_sensor]
        if ahead[p.ahead_sensor] <= p.ahead_clear_m:
            return None
        if min(left, right) < p.too_close_m or max(left, right) >= p.narrow_m:
            return None
        if any(ahead[j] < p.side_clear_m for j in p.side_sensors):
            return None
        if p.side_near_m is not None and any(ahead[j] < p.side_near_m for j in p.side_sensors):
            return p.forward_move
        if left - right > p.balance_m:
            return p.arc_left_move
        if right - left > p.balance_m:
            return p.arc_right_move
        return p.forward_move

    def wall_alongside(self, sides: tuple[float, ...], ahead: tuple[float, ...]) -> bool:
        """True when, on one side, the side beam and the beam looking out to that side both
        read nearer than ``wall_m``: something long beside the robot (a wall), which a turn
        away from it would only point at the next one. A bucket is too small for both."""
        p = self.params
        if p.wall_m is None:
            return False
        (out_left, out_right), w = p.side_sensors, p.wall_m
        return (sides[p.left_sensor] < w and ahead[out_left] < w) or (
            sides[p.right_sensor] < w and ahead[out_right] < w
        )

    async def run(self) -> None:
        p = self.params
        sides, ahead = self.inputs.range, self.inputs.ahead
        drive = self.inputs.get("drive") if p.yield_to else None
        loop = asyncio.get_running_loop()
        # Since when a yield_to layer has been in control without a break (inf: it is not).
        since = math.inf
        while True:
            await sides.next()
            move = self.decide(sides.value, ahead.value)
            if drive is not None:
                state: MotorState = drive.value
                if state.winner is not None and state.winner in p.yield_to:
                    now = loop.time()
                    since = min(since, now)
                    wall = self.wall_alongside(sides.value, ahead.value)
                    if now - since < p.yield_s - 1e-9 and not wall:
                        move = None
                else:
                    since = math.inf
            if move is None:
                if self.proposal is not None:
                    self.release()
            elif move != self.proposal:
                self.propose(move)
