"""Random walk: drive forward for a random time, then spin in place for a random time.

Seed, 2.1: "the robot cruises around the arena by driving forward for a random amount of
time, then spinning in place for a random time."
"""

from __future__ import annotations

import asyncio

from pydantic import Field, model_validator

from subsume.core.behaviour import Behaviour, Moment
from subsume.core.registry import register
from subsume.schema.base import StrictModel


class RandomWalkParams(StrictModel):
    forward_s: tuple[float, float] = Field(
        (1.0, 4.0), description="shortest and longest forward stretch, seconds"
    )
    spin_s: tuple[float, float] = Field(
        (0.3, 1.5), description="shortest and longest spin, seconds"
    )
    forward_move: str = "forward"
    spin_moves: list[str] = Field(
        default_factory=lambda: ["spin_left", "spin_right"],
        min_length=1,
        description="one is picked at random for each spin",
    )

    @model_validator(mode="after")
    def _ranges(self) -> RandomWalkParams:
        for name in ("forward_s", "spin_s"):
            lo, hi = getattr(self, name)
            if not 0 < lo <= hi:
                raise ValueError(f"{name} must be (min, max) with 0 < min <= max")
        return self


@register("random_walk")
class RandomWalk(Behaviour[RandomWalkParams]):
    """Always wants control: the bottom layer of a stack."""

    Params = RandomWalkParams
    MOVE_FIELDS = ("forward_move", "spin_moves")
    ALWAYS_ACTIVE = True

    @classmethod
    def explain(cls, params: RandomWalkParams, moment: Moment) -> str:
        return "always proposes: the bottom layer wanders when nobody else wants control"

    async def run(self) -> None:
        p = self.params
        rng = self.rng
        while True:
            self.propose(p.forward_move)
            await asyncio.sleep(rng.uniform(*p.forward_s))
            self.propose(p.spin_moves[rng.randrange(len(p.spin_moves))])
            await asyncio.sleep(rng.uniform(*p.spin_s))
