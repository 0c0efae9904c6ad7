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
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from pydantic import BaseModel, Field, model_validator

from subsume.core.behaviour import (
    DISTANCES,
    Behaviour,
    Moment,
    SignalInfo,
    expect_indices,
    expect_unit,
)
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
        return self


@register("passage")
class Passage(Behaviour[PassageParams]):
    """Drives on through a corridor or a doorway, where a spinning avoidance gets stuck."""

    Params = PassageParams
    INPUTS = ("range", "ahead")
    MOVE_FIELDS = ("forward_move", "arc_left_move", "arc_right_move")

    @classmethod
    def check_inputs(
        cls, params: BaseModel, inputs: Mapping[str, SignalInfo]
    ) -> list[tuple[tuple[str | int, ...], str]]:
        problems = expect_unit("range", inputs, "m", DISTANCES)
        problems += expect_unit("ahead", inputs, "m", DISTANCES)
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

    async def run(self) -> None:
        sides, ahead = self.inputs.range, self.inputs.ahead
        while True:
            await sides.next()
            move = self.decide(sides.value, ahead.value)
            if move is None:
                if self.proposal is not None:
                    self.release()
            elif move != self.proposal:
                self.propose(move)
