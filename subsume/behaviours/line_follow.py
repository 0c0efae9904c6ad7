"""Line following: steer to keep a dark tape line under the middle of a line-sensor row.

Input slot ``line``: a ``line`` sensor (a row of reflectance readings, element 0 rightmost).
Each reading, the elements darker than ``line_below`` say where the line is: their
darkness-weighted mean position, from -1 (under the rightmost element) to +1 (under the
leftmost). The behaviour proposes raw powers that turn toward it in proportion
(``gain``), slowing down on a sharp error (``slow_down``). When no element sees the line it
turns toward the side where it was last seen for up to ``search_s``, then releases: a lower
layer may look for the line elsewhere.

>>> LineFollow.line_position((0.8, 0.8, 0.1, 0.8, 0.8), 0.5)
0.0
>>> LineFollow.line_position((0.8, 0.8, 0.8, 0.8, 0.1), 0.5)
1.0
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Mapping, Sequence
from typing import Literal

from pydantic import BaseModel, Field

from subsume.core.behaviour import Behaviour, SignalInfo, expect_kind
from subsume.core.registry import register
from subsume.schema.base import StrictModel


class LineFollowParams(StrictModel):
    line_below: float = Field(
        0.5, gt=0, le=1, description="a reading below this is over the (dark) line"
    )
    cruise_power: float = Field(0.6, gt=0, le=1, description="power of both wheels on the line")
    gain: float = Field(
        0.5, ge=0, le=2, description="steering power per unit of line position (+-1: an end)"
    )
    slow_down: float = Field(
        0.5, ge=0, le=1, description="share of cruise_power taken off at the row's end"
    )
    search_s: float = Field(
        1.5, ge=0, description="turn toward where the line was last seen for this long, seconds"
    )
    search_power: tuple[float, float] = Field(
        (-0.2, 0.5), description="(inner, outer) wheel powers while searching"
    )
    search_first: Literal["left", "right"] = Field(
        "left", description="the way to search when the line was never seen off-centre"
    )


@register("line_follow")
class LineFollow(Behaviour[LineFollowParams]):
    """Proposes raw powers while it sees the line (and a little after); releases off it."""

    INPUTS = ("line",)

    @classmethod
    def check_inputs(
        cls, params: BaseModel, inputs: Mapping[str, SignalInfo]
    ) -> list[tuple[tuple[str | int, ...], str]]:
        return expect_kind("line", inputs, "line")

    @staticmethod
    def line_position(readings: Sequence[float], line_below: float) -> float | None:
        """Where the line is under the row, -1 (rightmost) to +1 (leftmost); None: not seen."""
        count = len(readings)
        middle = 0.5 * (count - 1)
        total = weighted = 0.0
        for i, value in enumerate(readings):
            dark = line_below - value
            if dark > 0.0:
                total += dark
                weighted += dark * (i - middle)
        if total == 0.0:
            return None
        return weighted / (total * middle) if middle > 0 else 0.0

    def steer(self, position: float) -> tuple[float, float]:
        """Powers that turn toward a line at ``position`` (+ = to the left)."""
        p = self.params
        cruise = p.cruise_power * (1.0 - p.slow_down * abs(position))
        turn = p.gain * position
        return (_clamp(cruise - turn), _clamp(cruise + turn))

    def search(self, side: float) -> tuple[float, float]:
        """Powers that turn toward ``side`` (+ = left) to find the line again."""
        inner, outer = self.params.search_power
        return (inner, outer) if side >= 0.0 else (outer, inner)

    async def run(self) -> None:
        p = self.params
        line = self.inputs.line
        loop = asyncio.get_running_loop()
        last_side = 1.0 if p.search_first == "left" else -1.0
        lost_since = math.inf
        while True:
            readings = await line.next()
            position = self.line_position(readings, p.line_below)
            now = loop.time()
            if position is not None:
                lost_since = math.inf
                if position != 0.0:
                    last_side = position
                self.propose(self.steer(position))
                continue
            lost_since = min(lost_since, now)
            if now - lost_since < p.search_s:
                self.propose(self.search(last_side))
            elif self.proposal is not None:
                self.release()


def _clamp(power: float) -> float:
    return -1.0 if power < -1.0 else 1.0 if power > 1.0 else power
