"""Rear guard: a back arc's blind rear does not swing into what a side beam saw.

A back arc (one wheel stopped, the other in reverse) swings the rear out to one side, where
no beam looks. Beams looking out to the sides see a bucket beside a shoulder before the
arc starts; once the arc has turned the robot they no longer do. This layer remembers, for
each side, when its side beam last read nearer than ``near_m``; when the layer in control
(the ``drive`` signal's winner) makes a back arc whose rear swings toward a side seen
within ``memory_s``, it makes ``left_move`` or ``right_move`` instead (by default a spin in
place away from that side) for ``hold_s``, and then gives control back. A round body
spinning in place sweeps nothing new; straight back it nears what stands beside and a
little behind it, and the other back arc swings the front into it.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Mapping

from pydantic import BaseModel, Field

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


class RearGuardParams(StrictModel):
    left_sensor: int = Field(0, ge=0, description="index of the beam looking out to the left")
    right_sensor: int = Field(2, ge=0, description="index of the beam looking out to the right")
    near_m: float = Field(0.25, gt=0, description="a side reading under this: something beside")
    memory_s: float = Field(3.0, ge=0, description="how long a side's sighting counts, seconds")
    hold_s: float = Field(1.0, gt=0, description="how long the move instead lasts, seconds")
    back_arc_left_move: str = Field(
        "back_arc_left", description="the back arc whose rear swings left"
    )
    back_arc_right_move: str = Field(
        "back_arc_right", description="the back arc whose rear swings right"
    )
    left_move: str = Field(
        "spin_right", description="instead of a back arc whose rear swings into the left"
    )
    right_move: str = Field(
        "spin_left", description="instead of a back arc whose rear swings into the right"
    )


@register("rear_guard")
class RearGuard(Behaviour[RearGuardParams]):
    """Turns a back arc about when its rear would swing into something a side beam saw."""

    Params = RearGuardParams
    INPUTS = ("range", "drive")
    MOVE_FIELDS = ("back_arc_left_move", "back_arc_right_move", "left_move", "right_move")

    @classmethod
    def check_inputs(
        cls, params: BaseModel, inputs: Mapping[str, SignalInfo]
    ) -> list[tuple[tuple[str | int, ...], str]]:
        problems = expect_unit("range", inputs, "m", DISTANCES)
        problems += expect_kind("drive", inputs, "motor")
        if problems:
            return problems
        sides = [
            (("params", field), getattr(params, field, 0))
            for field in ("left_sensor", "right_sensor")
        ]
        return expect_indices("range", inputs, sides, "rangefinders")

    @classmethod
    def explain(cls, params: RearGuardParams, moment: Moment) -> str:
        if moment.proposal is None:
            return "no back arc swinging toward a side seen near"
        return (
            f"a back arc swung toward a side seen within near_m {params.near_m:g} m"
            f" in the last {params.memory_s:g} s: a spin away instead"
        )

    def swing_side(self, move: str) -> str | None:
        """The side a move's rear swings to, for the two back arcs; None for any other."""
        p = self.params
        if move == p.back_arc_left_move:
            return "left"
        if move == p.back_arc_right_move:
            return "right"
        return None

    async def run(self) -> None:
        p = self.params
        rng, drive = self.inputs.range, self.inputs.drive
        loop = asyncio.get_running_loop()
        seen = {"left": -math.inf, "right": -math.inf}
        until = -math.inf
        while True:
            state: MotorState = await drive.next()
            now = loop.time()
            readings = rng.value
            if float(readings[p.left_sensor]) < p.near_m:
                seen["left"] = now
            if float(readings[p.right_sensor]) < p.near_m:
                seen["right"] = now
            if self.proposal is not None:
                if now >= until - 1e-9:
                    self.release()
                continue
            if state.winner == self.name:
                continue
            side = self.swing_side(state.move)
            if side is not None and now - seen[side] <= p.memory_s + 1e-9:
                self.propose(p.left_move if side == "left" else p.right_move)
                until = now + p.hold_s
