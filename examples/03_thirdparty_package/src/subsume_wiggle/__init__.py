"""subsume-wiggle: a cruise that weaves left and right, as a third-party behaviour type.

Installed, it is the behaviour type ``wiggle`` (through the ``subsume.behaviours`` entry
point in this package's ``pyproject.toml``); it is also ``subsume_wiggle:Wiggle`` by import
path.
"""

from __future__ import annotations

import asyncio

from pydantic import Field

import subsume

__all__ = ["Wiggle", "WiggleParams"]


class WiggleParams(subsume.StrictModel):
    period_s: float = Field(1.5, gt=0, description="time on each arc before swapping, seconds")
    left_move: str = Field("arc_left", description="the move that weaves left")
    right_move: str = Field("arc_right", description="the move that weaves right")


class Wiggle(subsume.Behaviour[WiggleParams]):
    """Always wants control: alternates ``left_move`` and ``right_move`` every ``period_s``."""

    MOVE_FIELDS = ("left_move", "right_move")
    ALWAYS_ACTIVE = True

    async def run(self) -> None:
        p = self.params
        moves = [p.left_move, p.right_move]
        turn = self.rng.randrange(2)  # which way first: seeded, so runs repeat
        while True:
            self.propose(moves[turn])
            await asyncio.sleep(p.period_s)
            turn = 1 - turn
