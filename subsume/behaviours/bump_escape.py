"""Bump escape: when the bumper is pressed, back off, then turn away from the touch.

A bumper sees what the rangefinders miss (low rocks, a lamp's base, a wall met at a grazing
angle). On a press the behaviour records a ``bump`` event, proposes ``back_move`` for
``back_s``, then turns away from the pressed side for a random time within ``turn_s``, and
releases. A press of both switches turns a random way. A press that comes within
``recent_s`` of the previous escape is a ``repeat``: the turn is doubled, so that a robot
wedged in a corner turns far enough to get out.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Mapping

from pydantic import BaseModel, Field, model_validator

from subsume.core.behaviour import Behaviour, SignalInfo, expect_kind
from subsume.core.registry import register
from subsume.schema.base import StrictModel


class BumpEscapeParams(StrictModel):
    back_s: float = Field(0.4, ge=0, description="how long to back off after a press, seconds")
    back_move: str = "back"
    turn_s: tuple[float, float] = Field(
        (0.4, 0.9), description="shortest and longest turn after backing off, seconds"
    )
    turn_left_move: str = Field("spin_left", description="the turn when the right side is hit")
    turn_right_move: str = Field("spin_right", description="the turn when the left side is hit")
    recent_s: float = Field(
        3.0, ge=0, description="pressed again within this long after an escape: turn twice as long"
    )

    @model_validator(mode="after")
    def _range(self) -> BumpEscapeParams:
        lo, hi = self.turn_s
        if not 0 < lo <= hi:
            raise ValueError("turn_s must be (min, max) with 0 < min <= max")
        return self


@register("bump_escape")
class BumpEscape(Behaviour[BumpEscapeParams]):
    """The top layer of a bumper robot: it acts only on touch, and always finishes its escape."""

    Params = BumpEscapeParams
    INPUTS = ("bump",)
    MOVE_FIELDS = ("back_move", "turn_left_move", "turn_right_move")

    @classmethod
    def check_inputs(
        cls, params: BaseModel, inputs: Mapping[str, SignalInfo]
    ) -> list[tuple[tuple[str | int, ...], str]]:
        return expect_kind("bump", inputs, "bump")

    def turn_for(self, left: bool, right: bool) -> str:
        """The turn away from the pressed side (a random one when both are pressed)."""
        p = self.params
        if left and right:
            return p.turn_left_move if self.rng.random() < 0.5 else p.turn_right_move
        return p.turn_right_move if left else p.turn_left_move

    async def run(self) -> None:
        p = self.params
        bump = self.inputs.bump
        loop = asyncio.get_running_loop()
        last_escape = -math.inf
        while True:
            left, right = await bump.next()
            if not (left or right):
                continue
            now = loop.time()
            repeat = now - last_escape <= p.recent_s
            side = "both" if left and right else "left" if left else "right"
            self.emit("bump", side=side, repeat=repeat)
            if p.back_s > 0:
                self.propose(p.back_move)
                await asyncio.sleep(p.back_s)
            turn_s = self.rng.uniform(*p.turn_s) * (2.0 if repeat else 1.0)
            self.propose(self.turn_for(left, right))
            await asyncio.sleep(turn_s)
            self.release()
            last_escape = loop.time()
